"""``shapecast evaluate`` on other layouts and its input errors."""

import json

import numpy as np

from shapecast.data.store import StoreWriter


def _cmu_store(path):
    rng = np.random.default_rng(1)
    with StoreWriter(path, kind="cmu", representation="cmu117", fps=25, compression=None) as w:
        for split in ("train", "test"):
            for action in ("jumping", "running"):
                t = np.arange(140)[:, None] / 25.0
                x = 0.3 * np.sin(2 * np.pi * rng.uniform(0.3, 1.0, (1, 117)) * t + rng.uniform(0, 6, (1, 117)))
                w.add(f"{split}.{action}_1", x.astype(np.float32), split=split, action=action, subaction="1")
        w.finish()
    return path


def test_cmu_layout_all_protocol_with_stride(tmp_path, run_cli):
    store = _cmu_store(tmp_path / "cmu.h5")
    out = tmp_path / "res"
    code, output = run_cli(
        [
            "evaluate",
            "-m",
            "zero_velocity",
            "-m",
            "constant_velocity",
            "--data",
            str(store),
            "--protocol",
            "all",
            "--stride",
            "10",
            "-o",
            str(out),
            "--renders",
            "0",
        ]
    )
    assert code == 0, output
    rows = json.loads((out / "results.json").read_text())
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["windows_per_action"] == {"jumping": 7, "running": 7}  # starts 0, 10, ..., 60 of 140 frames
    assert cfg["primary_metric"] == "mpjpe_mm"
    zv = {
        r["horizon_ms"]: r["value"]
        for r in rows
        if r["model"] == "zero_velocity" and r["action"] == "average" and r["metric"] == "mpjpe_mm"
    }
    assert list(zv) == [80, 160, 320, 400, 560, 1000] and all(v > 0 for v in zv.values())
    assert zv[80] < zv[1000]
    assert "Rank of the average" in (out / "report.md").read_text()


def test_input_errors_are_one_line_exit_2(tmp_path, run_cli):
    store = _cmu_store(tmp_path / "cmu.h5")
    base = ["evaluate", "--data", str(store), "-o", str(tmp_path / "o"), "--renders", "0"]
    cases = [
        (["-m", "martinez", "--protocol", "all"], "must be trained"),
        # fixed-rate protocols need whole frames ("all" reads a horizon at its nearest frame)
        (["-m", "zero_velocity", "--protocol", "thesis1000", "--horizons", "90"], "whole number of frames"),
        (["-m", "zero_velocity", "--protocol", "martinez8"], "found no usable action"),  # no sub-action 2
        (["-m", "zero_velocity", "--protocol", "all", "--split", "val"], "no split 'val'"),
        (["-c", str(tmp_path / "missing.pt"), "--protocol", "all"], "missing.pt"),
        (["--protocol", "all"], "at least one --checkpoint or --model"),
    ]
    for extra, message in cases:
        code, output = run_cli(base + extra)
        assert code == 2 and message in output and "Traceback" not in output, (extra, output)


def test_sample_renders_are_written_and_linked(tmp_path, run_cli):
    rng = np.random.default_rng(2)
    store = tmp_path / "smpl.h5"
    with StoreWriter(store, kind="thesis", representation="smpl72", fps=25, compression=None) as w:
        for split in ("train", "test"):
            t = np.arange(110)[:, None] / 25.0
            poses = 0.3 * np.sin(2 * np.pi * 0.7 * t + rng.uniform(0, 6, (1, 72)))
            w.add(f"{split}.walk", poses.astype(np.float32), betas=rng.normal(0, 1, 10), split=split, action="walk")
        w.finish()
    out = tmp_path / "res"
    code, output = run_cli(
        [
            "evaluate",
            "-m",
            "zero_velocity",
            "--data",
            str(store),
            "--protocol",
            "thesis1000",
            "-o",
            str(out),
            "--renders",
            "1",
        ]
    )
    assert code == 0, output
    strip = out / "samples" / "walk_0_strip.png"
    import imageio.v3 as iio

    image = iio.imread(strip)
    assert image.ndim == 3 and image.shape[0] > 200 and image.std() > 5  # two rows of bodies, not blank
    assert "(samples/walk_0_strip.png)" in (out / "report.md").read_text()


def test_tables_of_positions_carry_every_baseline(tmp_path, run_cli):
    """Where the table is MPJPE the three baselines are scored beside the models given (the damped
    one fitted on the train split: it beats zero-velocity on this smooth motion's first frames);
    not where it is Euler, nor with --no-baselines; a store without a train split leaves the
    damped one out with a note."""
    store = _cmu_store(tmp_path / "cmu.h5")

    def models(*extra):
        out = tmp_path / "r"
        code, output = run_cli(
            ["evaluate", "-m", "zero_velocity", "--data", str(store), "-o", str(out), "--renders", "0", *extra]
        )
        assert code == 0, output
        rows = json.loads((out / "results.json").read_text())
        return {
            r["model"]: r["value"]
            for r in rows
            if r["action"] == "average" and r["metric"] == "mpjpe_mm" and r["horizon_ms"] == 80
        }, output

    scored, _ = models("--protocol", "all", "--stride", "10")
    assert set(scored) == {"zero_velocity", "constant_velocity", "damped_velocity"}
    assert scored["damped_velocity"] < scored["zero_velocity"]
    assert set(models("--protocol", "all", "--stride", "10", "--no-baselines")[0]) == {"zero_velocity"}
    assert set(models("--protocol", "thesis1000")[0]) == {"zero_velocity"}  # an Euler table
    test_only = tmp_path / "test_only.h5"
    with StoreWriter(test_only, kind="cmu", representation="cmu117", fps=25, compression=None) as w:
        x = 0.3 * np.sin(np.arange(140)[:, None] / 10.0 + np.arange(117)[None]).astype(np.float32)
        w.add("test.jumping_1", x, split="test", action="jumping", subaction="1")
        w.finish(stats_over="all")
    out = tmp_path / "t"
    code, output = run_cli(
        ["evaluate", "-m", "zero_velocity", "--data", str(test_only), "-p", "all", "-o", str(out), "--renders", "0"]
    )
    assert code == 0 and "damped_velocity left out" in output and "--fit-data" in output, output
    code, output = run_cli(
        [
            "evaluate",
            "-m",
            "zero_velocity",
            "--data",
            str(test_only),
            "-p",
            "all",
            "-o",
            str(out),
            "--renders",
            "0",
            "--fit-data",
            str(store),
        ]
    )
    assert code == 0 and "damped_velocity" in (out / "report.md").read_text(), output


def test_bundled_checkpoints_by_name(tmp_path, run_cli):
    """`-c martinez` is the bundled martinez (no such file here): the same rows as its path gives; a
    name that is neither a file nor bundled is one error line naming the choices."""
    from shapecast.forecast.predictor import bundled_checkpoint
    from shapecast.sample_data import CMU_SMPL

    def rows(*checkpoints):
        out = tmp_path / "r"
        args = ["evaluate", "--data", str(CMU_SMPL), "-p", "all", "--stride", "50", "--no-baselines", "-o", str(out)]
        code, output = run_cli([*args, "--renders", "0", *[a for c in checkpoints for a in ("-c", str(c))]])
        assert code == 0, output
        return [
            (r["model"], r["action"], r["horizon_ms"], r["value"])
            for r in json.loads((out / "results.json").read_text())
        ]

    by_name = rows("martinez", "dct_mlp")
    assert {r[0] for r in by_name} == {"martinez", "dct_mlp"}
    assert by_name == rows(bundled_checkpoint("martinez"), bundled_checkpoint("dct_mlp"))
    code, output = run_cli(["evaluate", "--data", str(CMU_SMPL), "-c", "nosuch", "-o", str(tmp_path / "x")])
    assert code == 2 and "nosuch: checkpoint not found (a file, or a bundled one: dct_mlp, martinez, sampler)" in output
    # motion packed at its capture rate: the error says how to pack it at the model's
    at_50 = tmp_path / "at_50.h5"
    with StoreWriter(at_50, kind="amass", representation="smpl72", fps=50, compression=None) as w:
        zeros = np.zeros((150, 72), np.float32)
        w.add("test.walk_1", zeros, trans=zeros[:, :3], betas=np.zeros(10, np.float32), split="test", action="walk")
        w.finish(stats_over="all")
    code, output = run_cli(["evaluate", "--data", str(at_50), "-c", "martinez", "-p", "all", "-o", str(tmp_path / "y")])
    assert code == 2 and "runs at 25 fps, the store at 50 fps (pack the source at the model's rate" in output, output
    assert "--fps 25" in output
