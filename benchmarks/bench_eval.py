"""Wall time of the mao256 protocol over 15 synthetic actions of Human3.6M size for dct_mlp.

    .venv/bin/python benchmarks/bench_eval.py [--device cpu] [--threads 2]

A synthetic h36m99 store with the real layout (subject S5 test with sub-actions 1 and 2 of each of
the 15 actions at their typical 25 fps lengths, ~1000-1600 frames, plus one training subject for
the statistics) is written to a temporary folder; an untrained dct_mlp (siMLPe's size: 48 blocks
over 50 frames, 10 frames per pass, rolled out to 25) is evaluated on the 15 x 256 windows with
every metric (Euler, exp-map, whole-window, MPJPE by FK of the 32 joints). Prints a table.
Target: <= 60 s on a 2-core CPU.
"""

from __future__ import annotations

import argparse
import platform
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
import torch


def _write_store(path: Path, rng: np.random.Generator) -> None:
    from shapecast.data.formats.h36m import H36M_ACTIONS
    from shapecast.data.store import StoreWriter

    with StoreWriter(path, kind="h36m", representation="h36m99", fps=25, compression=None) as w:
        for subject, split in (("S1", "train"), ("S5", "test")):
            for action in H36M_ACTIONS:
                for sub in ("1", "2"):
                    t = int(rng.integers(1000, 1600))
                    time_s = np.arange(t)[:, None] / 25.0
                    x = 0.4 * np.sin(2 * np.pi * rng.uniform(0.2, 1.2, (1, 99)) * time_s + rng.uniform(0, 6, (1, 99)))
                    x[:, :3] *= 1000.0
                    w.add(
                        f"{subject}.{action}_{sub}",
                        x.astype(np.float32),
                        split=split,
                        subject=subject,
                        action=action,
                        subaction=sub,
                    )
        w.finish()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--batch-size", type=int, default=256)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    from shapecast.evaluation.evaluate import evaluate_predictors, load_eval_data
    from shapecast.evaluation.protocols import PROTOCOLS
    from shapecast.forecast.predictor import Predictor

    with tempfile.TemporaryDirectory() as tmp:
        store = Path(tmp) / "h36m_synthetic.h5"
        t0 = time.perf_counter()
        _write_store(store, np.random.default_rng(0))
        t_pack = time.perf_counter() - t0
        t0 = time.perf_counter()
        data = load_eval_data(store)
        t_load = time.perf_counter() - t0
        torch.manual_seed(0)
        predictor = Predictor.from_model(
            "dct_mlp",
            representation="h36m99",
            fps=25,
            past_frames=50,
            mean=data.mean,
            std=data.std,
            device=args.device,
            output_frames=10,
            num_blocks=48,
        )
        protocol = PROTOCOLS["mao256"]
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            windows = protocol.windows(data.sequences)
        t_windows = time.perf_counter() - t0
        t0, c0 = time.perf_counter(), time.process_time()
        (result,) = evaluate_predictors(
            [predictor], data, protocol, windows, batch_size=args.batch_size, device=args.device
        )
        t_eval, c_eval = time.perf_counter() - t0, time.process_time() - c0

    n = sum(result.windows.values())
    rows = [
        ("write synthetic store (not timed in target)", t_pack),
        ("load store", t_load),
        ("draw windows (15 x 256)", t_windows),
        ("predict + all metrics", t_eval),
        ("total (load + draw + evaluate)", t_load + t_windows + t_eval),
    ]
    print(
        f"mao256, dct_mlp (48 blocks), {len(result.windows)} actions, {n} windows, device {args.device}, "
        f"{args.threads} threads"
    )
    print(
        f"machine: {platform.processor() or platform.machine()}, {torch.get_num_threads()} torch threads, torch "
        f"{torch.__version__}"
    )
    print(f"{'step':<46} {'seconds':>8}")
    for name, sec in rows:
        print(f"{name:<46} {sec:8.2f}")
    print(f"{'predict + all metrics, CPU time of this process':<46} {c_eval:8.2f}")
    print(f"{'windows per second (wall)':<46} {n / t_eval:8.1f}")
    print(f"average MPJPE at 1000 ms (untrained model): {result.value('average', 'mpjpe_mm', 1000):.1f} mm")


if __name__ == "__main__":
    main()
