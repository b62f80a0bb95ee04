"""Speed of every registered model: parameters, training iterations/s at batch 16 and 256, and
inference time of one 25-frame (1 s) forecast from 50 observed frames at batch 1 and per sequence
at batch 256. Model sizes come from a config folder (default configs/cmu_smpl, the bundled CPU
models; configs/thesis or configs/h36m for the published sizes).

    .venv/bin/python benchmarks/bench_models.py [--configs configs/cmu_smpl] [--device cpu] [--threads 1] [--onnx]

``--onnx`` adds the same batch-1 forecast exported to ONNX (``shapecast.forecast.onnx_export``, the
rollout inside the graph) and run by onnxruntime on the CPU with as many threads.

``--step-variants`` times one training step at batch 256 (forward, backward, Adam) of each model
four ways: as it is, under bf16 autocast, with ``torch.compile``, and with both (compile time
excluded but printed), wall clock and process CPU time; the siMLPe-size setting is
``--configs configs/h36m --dim 99 --models dct_mlp --threads 2 --step-variants``.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import tempfile
import time
from pathlib import Path

import torch
from rich.console import Console
from rich.table import Table

from shapecast.data.representation import REPRESENTATIONS
from shapecast.models import available_models, build_model
from shapecast.training.config import load_config

REPO = Path(__file__).resolve().parents[1]
TARGETS_MS = {"dct_mlp": 2.0, "martinez": 15.0}
ONNX_TARGETS_MS = {"dct_mlp": 0.5}


def layout(dim: int) -> dict:
    """input_dim and the (first) representation of that many values per frame (the physics floor's geometry)."""
    return {"input_dim": dim, "representation": next(r.name for r in REPRESENTATIONS.values() if r.dim == dim)}


def settings_for(name: str, configs: Path, dim: int) -> tuple[dict, int, int]:
    """Model settings, past and future frames from ``configs/<name>.yaml`` (or the defaults)."""
    path = next((p for p in sorted(configs.glob("*.yaml")) if load_config(p).model["name"] == name), None)
    if path is None:
        return layout(dim), 50, 25
    cfg = load_config(path)
    s = {k: v for k, v in cfg.model.items() if k != "name"}
    if "future_frames" in build_model(name, **layout(dim)).config.to_dict() and "future_frames" not in s:
        s["future_frames"] = cfg.data.future_frames
    return {**s, **layout(dim), "past_frames": cfg.data.past_frames}, cfg.data.past_frames, cfg.data.future_frames


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def time_call(fn, device: torch.device, repeats: int, min_s: float = 0.5) -> float:
    """Median seconds of ``fn()`` over ``repeats`` timed calls (at least ``min_s`` in total)."""
    fn()
    _sync(device)
    times = []
    start = time.perf_counter()
    while len(times) < repeats or time.perf_counter() - start < min_s:
        t = time.perf_counter()
        fn()
        _sync(device)
        times.append(time.perf_counter() - t)
        if len(times) >= 200:
            break
    return statistics.median(times)


def bench(name: str, settings: dict, past: int, future: int, dim: int, device: torch.device, repeats: int) -> dict:
    torch.manual_seed(0)
    model = build_model(name, **settings).to(device)
    params = sum(p.numel() for p in model.parameters())
    row = {"model": name, "params": params}
    for batch in (16, 256):
        if not model.trainable:
            row[f"train_{batch}"] = None
            continue
        x = torch.randn(batch, past + future, dim, device=device)
        opt = torch.optim.Adam(model.parameters(), lr=1e-4)

        def step(x=x, opt=opt):
            loss, _ = model.loss(x[:, :past], x[:, past:])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()

        row[f"train_{batch}"] = 1.0 / time_call(step, device, max(3, repeats // 4))
    model.eval()
    for batch in (1, 256):
        x = torch.randn(batch, past, dim, device=device)
        with torch.inference_mode():
            s = time_call(lambda x=x: model(x, 25), device, repeats)
        row[f"infer_{batch}_ms"] = 1000 * s / batch
    return row


def onnx_infer_ms(name: str, settings: dict, dim: int, threads: int, repeats: int) -> float | None:
    """Batch-1 ms of the 25-frame forecast as ONNX in onnxruntime (None for a stochastic model:
    ONNX export covers the deterministic ones)."""
    import onnxruntime as ort

    from shapecast.forecast.onnx_export import export_predictor
    from shapecast.forecast.predictor import Predictor

    torch.manual_seed(0)
    model = build_model(name, **settings)
    if getattr(model, "stochastic", False):
        return None
    predictor = Predictor(
        model, torch.zeros(dim), torch.ones(dim), layout(dim)["representation"], device="cpu", range_check=False
    )
    options = ort.SessionOptions()
    options.intra_op_num_threads = threads
    with tempfile.TemporaryDirectory() as tmp:
        export_predictor(predictor, Path(tmp) / "m.onnx", frames=25, progress=False)
        session = ort.InferenceSession(str(Path(tmp) / "m.onnx"), options, providers=["CPUExecutionProvider"])
    feed = {"past": torch.randn(1, predictor.past_frames, dim).numpy()}  # the graph reads exactly past_frames
    return 1000 * time_call(lambda: session.run(None, feed), torch.device("cpu"), repeats)


def step_variants(
    name: str, settings: dict, past: int, future: int, dim: int, device: torch.device, repeats: int
) -> list[tuple[str, float, float, float]]:
    """[(variant, median wall s/step, mean CPU s/step, first step s)] of a batch-256 training step."""
    out = []
    for variant in ("eager", "bf16 autocast", "torch.compile", "torch.compile + bf16"):
        torch.manual_seed(0)
        model = build_model(name, **settings).to(device)
        x = torch.randn(256, past + future, dim, device=device)
        opt = torch.optim.Adam(model.parameters(), lr=1e-4)
        loss_fn = torch.compile(model.loss) if variant.startswith("torch.compile") else model.loss

        def step(variant=variant, loss_fn=loss_fn, x=x, opt=opt):
            with torch.autocast(device.type, dtype=torch.bfloat16, enabled="bf16" in variant):
                loss, _ = loss_fn(x[:, :past], x[:, past:])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            _sync(device)

        t0 = time.perf_counter()
        step()
        first = time.perf_counter() - t0
        walls, cpu0 = [], time.process_time()
        for _ in range(repeats):
            t = time.perf_counter()
            step()
            walls.append(time.perf_counter() - t)
        out.append((variant, statistics.median(walls), (time.process_time() - cpu0) / repeats, first))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--configs", type=Path, default=REPO / "configs" / "cmu_smpl")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--threads", type=int, default=1, help="torch intra-op threads on CPU")
    ap.add_argument("--dim", type=int, default=72, help="feature dimension (72 smpl72, 99 h36m99, 117 cmu117)")
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--models", nargs="*", default=None)
    ap.add_argument(
        "--step-variants",
        action="store_true",
        help="time a batch-256 training step as is, under bf16 autocast and compiled",
    )
    ap.add_argument(
        "--onnx", action="store_true", help="also time the batch-1 forecast exported to ONNX, in onnxruntime (CPU)"
    )
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    where = (
        torch.cuda.get_device_name(device)
        if device.type == "cuda"
        else f"{platform.processor() or platform.machine()}, {args.threads} thread(s)"
    )
    if args.step_variants:
        table = Table(
            title=f"training step at batch 256 on {device} ({where}); D={args.dim}, sizes from {args.configs.name}"
        )
        for col in ("model", "variant", "wall s/step", "CPU s/step", "first step s", "target"):
            table.add_column(col, justify="left" if col in ("model", "variant") else "right")
        for name in args.models or [n for n in available_models() if build_model(n, **layout(args.dim)).trainable]:
            settings, past, future = settings_for(name, args.configs, args.dim)
            for variant, wall, cpu, setup in step_variants(
                name, settings, past, future, args.dim, device, max(3, args.repeats // 4)
            ):
                target = (
                    "<= 0.25 s " + ("ok" if wall <= 0.25 else "MISSED") if name == "dct_mlp" and args.dim == 99 else ""
                )
                table.add_row(name, variant, f"{wall:.3f}", f"{cpu:.3f}", f"{setup:.1f}", target)
        Console(width=160).print(table)
        return
    table = Table(
        title=f"shapecast models on {device} ({where}); D={args.dim}, 50 observed -> 25 predicted frames; sizes from "
        f"{args.configs.name}"
    )
    onnx_cols = ("onnx ms b1", "onnx target b1") if args.onnx else ()
    for col in (
        "model",
        "params",
        "train it/s b16",
        "train it/s b256",
        "infer ms b1",
        "infer ms/seq b256",
        "target b1",
        *onnx_cols,
    ):
        table.add_column(col, justify="left" if col == "model" else "right")
    fmt = lambda v, f: "-" if v is None else format(v, f)  # noqa: E731
    for name in args.models or available_models():
        settings, past, future = settings_for(name, args.configs, args.dim)
        r = bench(name, settings, past, future, args.dim, device, args.repeats)
        target = TARGETS_MS.get(name)
        verdict = "" if target is None else f"<= {target:g} ms {'ok' if r['infer_1_ms'] <= target else 'MISSED'}"
        onnx = []
        if args.onnx:
            ms = onnx_infer_ms(name, settings, args.dim, args.threads, args.repeats)
            target = ONNX_TARGETS_MS.get(name)
            onnx = [
                fmt(ms, ".2f"),
                "" if target is None or ms is None else f"<= {target:g} ms {'ok' if ms <= target else 'MISSED'}",
            ]
        table.add_row(
            name,
            f"{r['params']:,}",
            fmt(r["train_16"], ".1f"),
            fmt(r["train_256"], ".2f"),
            f"{r['infer_1_ms']:.2f}",
            f"{r['infer_256_ms']:.3f}",
            verdict,
            *onnx,
        )
    Console(width=160).print(table)


if __name__ == "__main__":
    main()
