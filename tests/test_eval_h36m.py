"""The Human3.6M protocols end to end on synthetic files of the real layout, against a literal
numpy port of the published zero-velocity computation (Martinez et al. 2017, baselines.py)."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from shapecast.data.store import StoreWriter

ACTIONS = ("walking", "eating")
SUBJECTS = ("S1", "S5", "S6")  # S5 is the test subject


def _synthetic_sequence(rng, lines: int, still: float = 0.25) -> np.ndarray:
    """(lines, 99) at 50 Hz: smooth joint rotations, some joints exactly still (as H3.6M's)."""
    t = np.arange(lines)[:, None] / 50.0
    freq = rng.uniform(0.2, 1.5, (1, 99))
    phase = rng.uniform(0, 2 * np.pi, (1, 99))
    amp = rng.uniform(0.05, 0.6, (1, 99))
    x = amp * np.sin(2 * np.pi * freq * t + phase) + rng.normal(0, 0.3, (1, 99))
    x[:, 0:3] = 1000 * x[:, 0:3]  # translation in mm
    x[:, [48, 49, 50, 63, 64, 65, 90, 91, 92]] = 0.0  # never-moving joints: constant columns
    x[:, 57] = still  # a constant but non-zero column (LeftForeArm about x: moves the hand)
    return x


def _write_h36m_tree(
    root: Path, lines=(420, 390), skip: tuple[str, ...] = ()
) -> dict[tuple[str, str, str], np.ndarray]:
    rng = np.random.default_rng(0)
    data = {}
    for subject in SUBJECTS:
        for action in ACTIONS:
            for sub in ("1", "2"):
                # column 57 is constant in training, at another value in the test subject: the Euler
                # protocol un-normalises it to the training mean, MPJPE (Mao) reads it as it is
                still = 0.4 if subject == "S5" else 0.25
                x = _synthetic_sequence(rng, lines[int(sub) - 1] + 10 * SUBJECTS.index(subject), still)
                data[(subject, action, sub)] = x
                path = root / subject / f"{action}_{sub}.txt"
                if f"{subject}/{action}_{sub}" in skip:
                    continue
                path.parent.mkdir(parents=True, exist_ok=True)
                np.savetxt(path, x, delimiter=",", fmt="%.8f")
    return data


def _expmap2rotmat(r):
    theta = np.linalg.norm(r)
    r0 = r / (theta + np.finfo(np.float32).eps)
    k = np.array([[0, -r0[2], r0[1]], [r0[2], 0, -r0[0]], [-r0[1], r0[0], 0]])
    return np.eye(3) + np.sin(theta) * k + (1 - np.cos(theta)) * k @ k


def _rotmat2euler(m):
    if m[0, 2] in (1, -1):
        e3 = 0.0
        d = np.arctan2(m[0, 1], m[0, 2])
        return np.array([d, np.pi / 2 if m[0, 2] == -1 else -np.pi / 2, e3])
    e2 = -np.arcsin(m[0, 2])
    c = np.cos(e2)
    return np.array([np.arctan2(m[1, 2] / c, m[2, 2] / c), e2, np.arctan2(m[0, 1] / c, m[0, 0] / c)])


def _reference_euler(
    data, predict, std_filter="truth", horizons=(1, 3, 7, 9, 13, 24), actions=ACTIONS
) -> dict[str, list[float]]:
    """The published procedure written out: 25 fps, train stats, constant columns -> mean,
    8 seeded windows, ``predict(window (75, 99)) -> (25, 99)``, Euler of every triple from column 3,
    columns 0:6 zeroed, the columns kept by the std over the 25 predicted frames of the ground
    truth (baselines.py) or of the prediction (translate.py)."""
    even = {k: v[::2] for k, v in data.items()}
    train = np.concatenate([v for (s, _, _), v in even.items() if s != "S5"])
    mean, std = train.mean(0), train.std(0)
    ignore = std < 1e-4
    out = {}
    for action in actions:
        seqs = {sub: even[("S5", action, sub)].copy() for sub in ("1", "2")}
        for x in seqs.values():
            x[:, ignore] = mean[ignore]
        rng = np.random.RandomState(1234567890)
        draws = []
        for _ in range(4):
            draws.append(("1", rng.randint(16, len(seqs["1"]) - 150)))
            draws.append(("2", rng.randint(16, len(seqs["2"]) - 150)))
        errors = []
        for sub, i in draws:
            sel = seqs[sub][i : i + 75]
            gt, pred = sel[50:].copy(), predict(sel)
            pred[:, ignore] = mean[ignore]
            for x in (gt, pred):
                for j in range(25):
                    for k in range(3, 97, 3):
                        x[j, k : k + 3] = _rotmat2euler(_expmap2rotmat(x[j, k : k + 3]))
                x[:, 0:6] = 0
            use = np.where(np.std(gt if std_filter == "truth" else pred, 0) > 1e-4)[0]
            errors.append(np.sqrt(((gt[:, use] - pred[:, use]) ** 2).sum(1)))
        mean_err = np.mean(errors, 0)
        out[action] = [float(mean_err[h]) for h in horizons]
    return out


def _reference_zero_velocity(data, horizons=(1, 3, 7, 9, 13, 24), actions=ACTIONS) -> dict[str, list[float]]:
    """Zero-velocity under the published procedure: the last observed frame repeated."""
    return _reference_euler(data, lambda sel: np.repeat(sel[49:50], 25, axis=0), "truth", horizons, actions)


def _pack_with_store_writer(data, path: Path, skip=()) -> Path:
    with StoreWriter(path, kind="h36m", representation="h36m99", fps=25, compression=None) as w:
        for (subject, action, sub), x in sorted(data.items()):
            if f"{subject}/{action}_{sub}" in skip:
                continue
            w.add(
                f"{subject}_{action}_{sub}",
                x[::2],
                split="test" if subject == "S5" else "train",
                subject=subject,
                action=action,
                subaction=sub,
            )
        w.finish()
    return path


def _rows(out: Path) -> list[dict]:
    return json.loads((out / "results.json").read_text())


def _evaluate_zero_velocity(run_cli, store: Path, out: Path, protocol: str = "martinez8") -> tuple[list[dict], str]:
    """``shapecast evaluate`` of zero-velocity on ``store`` -> (rows of results.json, console output)."""
    code, output = run_cli(
        [
            "evaluate",
            "--model",
            "zero_velocity",
            "--data",
            str(store),
            "--protocol",
            protocol,
            "-o",
            str(out),
            "--renders",
            "0",
        ]
    )
    assert code == 0, output
    return _rows(out), output


def _euler_curve(rows: list[dict], action: str) -> list[float]:
    return [
        next(x["value"] for x in rows if x["action"] == action and x["metric"] == "euler" and x["horizon_ms"] == h)
        for h in (80, 160, 320, 400, 560, 1000)
    ]


def test_zero_velocity_martinez8_matches_literal_recipe(tmp_path, run_cli):
    data = _write_h36m_tree(tmp_path / "h36m")
    store = _pack_with_store_writer(data, tmp_path / "h36m.h5")
    out = tmp_path / "res"
    rows, output = _evaluate_zero_velocity(run_cli, store, out)
    ref = _reference_zero_velocity(data)
    for action in ACTIONS:
        got = _euler_curve(rows, action)
        np.testing.assert_allclose(got, ref[action], rtol=1e-5, atol=1e-6)
    avg = [x for x in rows if x["action"] == "average" and x["metric"] == "euler" and x["horizon_ms"] == 1000]
    assert avg[0]["value"] == pytest.approx(np.mean([ref[a][-1] for a in ACTIONS]), rel=1e-5)
    assert {x["metric"] for x in rows} == {"euler", "euler_all", "expmap", "expmap_all", "expmap_norm_mse", "mpjpe_mm"}
    assert (out / "report.md").exists() and (out / "curves_euler.png").stat().st_size > 1000
    assert (out / "results.csv").read_text().startswith("model,action,metric,horizon_ms,value")
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["windows_per_action"] == {"eating": 8, "walking": 8}


def test_mao256_zero_velocity_mpjpe_against_direct_fk(tmp_path, run_cli):
    from scipy.spatial.transform import Rotation

    from shapecast.body.skeletons import h36m_skeleton

    data = _write_h36m_tree(tmp_path / "h36m")
    store = _pack_with_store_writer(data, tmp_path / "h36m.h5")
    out = tmp_path / "res"
    rows, output = _evaluate_zero_velocity(run_cli, store, out, "mao256")
    # Reference: the row-vector FK of the H3.6M files in mm, global rotation and translation zeroed.
    skel = h36m_skeleton()
    offsets_mm = skel.offsets_m * 1000

    def fk_mm(frame):
        frame = frame.copy()
        frame[0:6] = 0
        rot = [None] * 32
        pos = np.zeros((32, 3))
        for j, p in enumerate(skel.parents):
            r_local = Rotation.from_rotvec(frame[3 + 3 * j : 6 + 3 * j]).as_matrix()
            if p < 0:
                rot[j], pos[j] = r_local, offsets_mm[j]
            else:
                rot[j] = r_local @ rot[p]  # row-vector convention: p = offset @ R_parent + p_parent
                pos[j] = offsets_mm[j] @ rot[p] + pos[p]
        return pos

    even = {k: v[::2] for k, v in data.items()}
    action = "walking"
    rng = np.random.RandomState(1234567890)
    errs = []
    for _ in range(128):
        for sub in ("1", "2"):
            x = even[("S5", action, sub)]
            i = rng.randint(16, len(x) - 150)
            last = fk_mm(x[i + 49])
            errs.append([np.linalg.norm(fk_mm(x[i + 50 + k]) - last, axis=1).mean() for k in (1, 9, 24)])
    ref = np.mean(errs, 0)
    got = [
        next(r["value"] for r in rows if r["action"] == action and r["metric"] == "mpjpe_mm" and r["horizon_ms"] == h)
        for h in (80, 400, 1000)
    ]
    np.testing.assert_allclose(got, ref, rtol=1e-4)
    assert math.isfinite(got[0]) and got[0] < got[-1]


def test_partial_copy_skips_action_with_warning(tmp_path, run_cli):
    data = _write_h36m_tree(tmp_path / "h36m")
    store = _pack_with_store_writer(data, tmp_path / "h36m.h5", skip=("S5/eating_2",))
    out = tmp_path / "res"
    rows, output = _evaluate_zero_velocity(run_cli, store, out)
    assert "skipping 'eating'" in output and "sub-action 2" in output
    assert {x["action"] for x in rows} == {"walking", "average"}


def test_pack_then_evaluate_end_to_end(tmp_path, run_cli):
    """``shapecast pack h36m`` on a partial file tree, then evaluate: pack warns about the missing
    files, the protocol skips the action that lost a test sub-action, the rest equals the recipe."""
    data = _write_h36m_tree(tmp_path / "h36m", skip=("S6/eating_1", "S5/eating_2"))
    for key in (("S6", "eating", "1"), ("S5", "eating", "2")):
        del data[key]
    store = tmp_path / "h36m.h5"
    code, output = run_cli(["pack", "h36m", str(tmp_path / "h36m"), "-o", str(store)])
    assert code == 0, output
    assert "partial Human3.6M copy" in output and "missing" in output  # (this tree has 2 of the 15 actions)
    out = tmp_path / "res"
    rows, output = _evaluate_zero_velocity(run_cli, store, out)
    assert "skipping 'eating'" in output
    assert {x["action"] for x in rows} == {"walking", "average"}
    ref = _reference_zero_velocity(
        {k: v for k, v in data.items() if k[1] == "walking" or k[0] != "S5"}, actions=("walking",)
    )
    got = _euler_curve(rows, "walking")
    np.testing.assert_allclose(got, ref["walking"], rtol=1e-4, atol=1e-5)


def test_bad_inputs_exit_2_with_one_line(tmp_path, run_cli):
    bogus = tmp_path / "x.h5"
    bogus.write_bytes(b"not hdf5")
    code, output = run_cli(["evaluate", "--model", "zero_velocity", "--data", str(bogus), "-o", str(tmp_path / "o")])
    assert code == 2 and "x.h5" in output and "Traceback" not in output
    data = _write_h36m_tree(tmp_path / "h36m")
    store = _pack_with_store_writer(data, tmp_path / "h36m.h5")
    code, output = run_cli(
        ["evaluate", "--model", "zero_velocity", "--data", str(store), "--protocol", "nope", "-o", str(tmp_path / "o")]
    )
    assert code == 2 and "unknown protocol" in output


def test_repeated_windows_are_weighted_by_their_draws(tmp_path):
    """Random protocols draw with replacement; scoring each distinct window once must equal the
    plain mean over all draws."""
    from shapecast.evaluation.evaluate import evaluate_predictors, load_eval_data
    from shapecast.evaluation.protocols import PROTOCOLS, Window
    from shapecast.forecast.predictor import baseline_predictor

    data = _write_h36m_tree(tmp_path / "h36m")
    ev = load_eval_data(_pack_with_store_writer(data, tmp_path / "h36m.h5"))
    zv = baseline_predictor("constant_velocity", ev)
    proto = PROTOCOLS["martinez8"]
    w1, w2 = Window("S5_walking_1", 20), Window("S5_walking_2", 40)
    (both,) = evaluate_predictors([zv], ev, proto, {"walking": [w1, w2, w1]})
    (one,) = evaluate_predictors([zv], ev, proto, {"walking": [w1]})
    (two,) = evaluate_predictors([zv], ev, proto, {"walking": [w2]})
    assert both.windows == {"walking": 3} and both.distinct == {"walking": 2}
    for m in ("euler", "mpjpe_mm", "expmap_all"):
        expected = (2 * one.curves["walking"][m] + two.curves["walking"][m]) / 3
        np.testing.assert_allclose(both.curves["walking"][m], expected, rtol=1e-10)
