"""``shapecast benchmark`` on a tiny synthetic SMPL store: trains two networks briefly, evaluates
them with the baselines, writes the thesis-style report; a second run reuses the checkpoints."""

import json

import numpy as np
import yaml

from shapecast.data.store import StoreWriter
from shapecast.evaluation.report import rank_table


def _smpl_store(path, rng):
    with StoreWriter(path, kind="thesis", representation="smpl72", fps=25, compression=None) as w:
        for k, action in enumerate(("walking", "eating", "waving")):
            for split, n in (("train", 2), ("test", 1)):
                for i in range(n):
                    t = np.arange(160)[:, None] / 25.0
                    poses = 0.3 * np.sin(2 * np.pi * (0.5 + 0.3 * k) * t + rng.uniform(0, 6, (1, 72)))
                    w.add(
                        f"{action}_{split}_{i}",
                        poses.astype(np.float32),
                        betas=rng.normal(0, 1, 10),
                        split=split,
                        action=action,
                        subject=f"s{i}",
                    )
        w.finish()


def test_benchmark_suite_end_to_end(tmp_path, run_cli, monkeypatch):
    monkeypatch.chdir(tmp_path)
    _smpl_store(tmp_path / "s.h5", np.random.default_rng(0))
    suite = {
        "name": "tiny suite",
        "data": "s.h5",
        "protocol": "thesis1000",
        "horizons_ms": [80, 160, 400, 1000],
        "out_dir": "report",
        "runs_dir": "runs",
        "baselines": ["zero_velocity"],
        "renders": 0,
        "train": {
            "data": {"past_frames": 50, "future_frames": 10},
            "optim": {"iterations": 3, "batch_size": 4},
            "eval": {"every": 1000, "windows": 4, "future_frames": 10},
            "run": {"progress": False, "log_every": 1},
        },
        "models": [
            {"model": {"name": "dct_mlp", "num_blocks": 2, "output_frames": 10}},
            {"label": "gru", "model": {"name": "martinez", "hidden_size": 16}, "train": {"optim": {"lr": 0.01}}},
        ],
    }
    (tmp_path / "suite.yaml").write_text(yaml.safe_dump(suite))
    code, out = run_cli(["benchmark", "--config", "suite.yaml"])
    assert code == 0, out
    rows = json.loads((tmp_path / "report/results.json").read_text())
    assert {r["model"] for r in rows} == {"dct_mlp", "gru", "zero_velocity"}
    assert {r["action"] for r in rows} == {"walking", "eating", "waving", "average"}
    md = (tmp_path / "report/report.md").read_text()
    assert "shapecast benchmark --config suite.yaml" in md and "Rank of the average" in md
    assert (tmp_path / "report/curves_euler.png").is_file()
    resolved = yaml.safe_load((tmp_path / "report/suite.yaml").read_text())
    assert [m["steps"] for m in resolved["models"]] == [3, 3]
    # a second run finds the same finished runs and does not train again
    code, out = run_cli(["benchmark", "--config", "suite.yaml"])
    assert code == 0, out
    resolved = yaml.safe_load((tmp_path / "report/suite.yaml").read_text())
    assert all(m["source"].startswith("reused") for m in resolved["models"])
    assert json.loads((tmp_path / "report/results.json").read_text()) == rows


class _R:
    def __init__(self, model, table):
        self.model, self.fps = model, 25.0
        self.curves = {a: {"euler": np.array(v, float)} for a, v in table.items()}

    def value(self, action, metric, h):
        k = round(h * self.fps / 1000) - 1
        if action == "average":
            return float(np.mean([c[metric][k] for c in self.curves.values()]))
        return float(self.curves[action][metric][k])


def test_rank_and_times_best_hand_case():
    # two horizons (40, 80 ms at 25 fps), three actions, three networks plus a baseline
    a = _R("a", {"x": [1, 5], "y": [1, 5], "z": [9, 5]})  # avg 3.67, 5
    b = _R("b", {"x": [2, 1], "y": [2, 9], "z": [2, 1]})  # avg 2, 3.67
    c = _R("c", {"x": [3, 6], "y": [3, 6], "z": [3, 6]})  # avg 3, 6
    zv = _R("zero_velocity", {"x": [0, 0], "y": [0, 0], "z": [0, 0]})
    models, rank, best = rank_table([a, b, c, zv], "euler", (40, 80))
    assert models == ["a", "b", "c"]
    assert rank.tolist() == [[3, 2], [1, 1], [2, 3]]
    assert best.tolist() == [[2, 1], [1, 2], [0, 0]]
