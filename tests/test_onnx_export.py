"""ONNX export (``shapecast.forecast.onnx_export``, ``shapecast export --checkpoint``): onnxruntime
gives torch's numbers within 1e-5 for every registered model and both bundled checkpoints, on
random and real inputs, and refuses inputs of the wrong shape."""

from __future__ import annotations

import warnings

import numpy as np
import onnx
import onnxruntime as ort
import pytest
import torch

from shapecast.data.store import Store
from shapecast.errors import InputError
from shapecast.forecast.onnx_export import OnnxForecaster, export_onnx, export_predictor
from shapecast.forecast.predictor import BUNDLED, Predictor, bundled_checkpoint
from shapecast.models import available_models, build_model, model_class
from shapecast.sample_data import CMU_SMPL

TOL = 1e-5
# Small settings, so that each export takes seconds; native horizons shorter than FRAMES, so the
# autoregressive rollout runs several chunks (the last one partial) inside the graph.
FRAMES = 10
SMALL = {
    "dct_mlp": dict(past_frames=10, output_frames=4, num_blocks=2, init_gain=1.0, relative_input=True),
    "erd": dict(past_frames=10, hidden_size=16, num_layers=2, future_frames=4),
    "erd_residual": dict(past_frames=10, hidden_size=16, num_layers=1, future_frames=4, input_type="hidden"),
    "martinez": dict(past_frames=10, hidden_size=16, velocity_carry=0.5, relative_input=True),
    "simple_residual": dict(past_frames=10, hidden_size=16, num_layers=2, future_frames=4, cell="lstm"),
    "srivastava": dict(past_frames=10, hidden_size=16, num_layers=1, future_frames=4),
    "sampler": dict(past_frames=10, hidden=16, future_frames=4, past_coefficients=5, dct_coefficients=4),
}


def _real_windows(frames: int, stride: int = 60, limit: int = 40) -> np.ndarray:
    """(N, frames, 72) windows of the bundled store's test sequences, every ``stride`` frames."""
    with Store(CMU_SMPL) as s:
        wins = [
            s.features(n)[i : i + frames]
            for n in s.split("test")
            for i in range(0, s.num_frames(n) - frames + 1, stride)
        ]
    return np.stack(wins[:limit]).astype(np.float32)


def _untrained(name: str) -> Predictor:
    """Model ``name`` with random weights and a random normalisation (both in the graph)."""
    torch.manual_seed(0)
    g = torch.Generator().manual_seed(1)
    mean, std = 0.1 * torch.randn(72, generator=g), 0.5 + torch.rand(72, generator=g)
    return Predictor.from_model(name, "smpl72", mean=mean, std=std, **SMALL.get(name, {}))


@pytest.fixture(scope="module")
def small_dct(tmp_path_factory):
    p = _untrained("dct_mlp")
    path = tmp_path_factory.mktemp("onnx") / "dct.onnx"
    export_predictor(p, path, frames=FRAMES, progress=False)
    return p, path


def test_the_physics_floor_and_its_fallback_match_torch(tmp_path):
    """A model on the physics floor (its extrapolation on SO(3) inside the rollout) with the range
    check, whose blend then goes towards the damped extrapolation: far out-of-range random poses
    blend all the way, real ones not at all."""
    torch.manual_seed(0)
    p = Predictor.from_model("dct_mlp", "smpl72", physics_floor=True, range_check=True, **SMALL["dct_mlp"])
    p.model.floor.set_steps(torch.linspace(0.9, -0.2, 25)[:, None].expand(25, 24))
    path = tmp_path / "floor.onnx"
    report = export_predictor(p, path, frames=FRAMES, progress=False)
    assert report.max_abs_diff <= TOL
    f = OnnxForecaster(path)
    assert f.session.get_outputs()[2].name == "fallback_weight"
    rand = (0.6 * torch.randn(3, p.past_frames, 72, generator=torch.Generator().manual_seed(5))).numpy()
    for x, blended in ((rand, True), (_real_windows(p.past_frames), False)):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            got, want = f.predict(x), p.predict_features(x, FRAMES)
        np.testing.assert_allclose(got, want, rtol=0, atol=TOL)
        np.testing.assert_allclose(f.last_range_check.weight, p.last_range_check.weight, rtol=0, atol=TOL)
        assert (f.last_range_check.weight >= 1).all() if blended else (f.last_range_check.weight == 0).all()
        assert f.last_range_check.fallback == "the damped extrapolation"


@pytest.mark.parametrize("name", available_models())
def test_every_registered_model_matches_torch(name, tmp_path):
    p = _untrained(name)
    path = tmp_path / f"{name}.onnx"
    if getattr(model_class(name), "stochastic", False):
        with pytest.raises(InputError, match="deterministic"):
            export_predictor(p, path, frames=FRAMES, progress=False)
        assert not path.exists()
        return
    report = export_predictor(p, path, frames=FRAMES, progress=False)
    assert report.max_abs_diff <= TOL
    f = OnnxForecaster(path)
    rand = (
        0.3 * torch.randn(3, p.past_frames, 72, generator=torch.Generator().manual_seed(5))
    ).numpy()  # batch 3: not the export's 2
    real = _real_windows(p.past_frames)
    for x in (rand, real):
        got, want = f.predict(x), p.predict_features(x, FRAMES)
        assert got.shape == (len(x), FRAMES, 72)
        np.testing.assert_allclose(got, want, rtol=0, atol=TOL)
    assert np.abs(f.predict(real) - real[:, -1:]).max() > 1e-3 or name == "zero_velocity"  # not a constant graph


def test_metadata_and_dynamic_batch(small_dct):
    p, path = small_dct
    m = onnx.load(path)
    onnx.checker.check_model(m, full_check=True)
    meta = {e.key: e.value for e in m.metadata_props}
    assert meta["representation"] == "smpl72" and meta["fps"] == "25" and meta["model"] == "dct_mlp"
    assert (meta["past_frames"], meta["frames"], meta["feature_dim"]) == ("10", str(FRAMES), "72")
    assert meta["shapecast_version"] and "NaN" in meta["outside_graph"] and "range_check" in meta
    dims = [
        [d.dim_param or d.dim_value for d in v.type.tensor_type.shape.dim] for v in (*m.graph.input, *m.graph.output)
    ]
    assert dims == [["batch", 10, 72], ["batch", FRAMES, 72]]
    assert not any(n.metadata_props for n in m.graph.node)  # no stack traces with this machine's paths
    f = OnnxForecaster(path)
    x = _real_windows(10)[:5]
    one = f.predict(x[0])  # (T, D) in, (frames, D) out, as Predictor
    np.testing.assert_allclose(one, p.predict_features(x[0], FRAMES), rtol=0, atol=TOL)
    np.testing.assert_allclose(f.predict(x)[0], one, rtol=0, atol=TOL)  # batch 1 and 5 agree


def test_wrong_inputs_are_refused(small_dct, tmp_path):
    _, path = small_dct
    f = OnnxForecaster(path)
    good = _real_windows(10)[:2]
    for bad, problem in [
        (good[:, :9], r"past must be \(B, 10, 72\)"),
        (good[..., :71], r"past must be \(B, 10, 72\)"),
        (good[None], r"past must be \(B, 10, 72\)"),
        (good.astype(np.int32), "floating-point"),
        (np.where(np.arange(72) == 3, np.nan, good), "NaN"),
    ]:
        with pytest.raises(InputError, match=problem) as e:
            f.predict(bad)
        assert str(path) in str(e.value)
    # onnxruntime itself, without the runner: past_frames and D are static in the graph.
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    for shape, index in [((2, 9, 72), 1), ((2, 10, 71), 2)]:
        with pytest.raises(Exception, match=f"(?s)invalid dimensions.*index: {index} Got"):
            session.run(None, {"past": np.zeros(shape, np.float32)})
    truncated = tmp_path / "cut.onnx"
    truncated.write_bytes(path.read_bytes()[:5000])
    foreign = tmp_path / "foreign.onnx"
    graph = onnx.helper.make_graph(
        [onnx.helper.make_node("Identity", ["x"], ["y"])],
        "g",
        [onnx.helper.make_tensor_value_info("x", onnx.TensorProto.FLOAT, [1])],
        [onnx.helper.make_tensor_value_info("y", onnx.TensorProto.FLOAT, [1])],
    )
    onnx.save(onnx.helper.make_model(graph, opset_imports=[onnx.helper.make_opsetid("", 18)]), foreign)
    for bad, problem in [
        (truncated, "not an ONNX model"),
        (foreign, "not a forecast exported by shapecast"),
        (tmp_path / "none.onnx", "not found"),
    ]:
        with pytest.raises(InputError, match=problem):
            OnnxForecaster(bad)


def test_action_model_takes_a_one_hot(tmp_path):
    torch.manual_seed(0)
    model = build_model("dct_mlp", input_dim=72, num_actions=2, **SMALL["dct_mlp"])
    p = Predictor(
        model,
        torch.zeros(72),
        torch.ones(72),
        actions=["walk", "run"],
        device="cpu",
        source="<test>",
        range_check=False,
    )
    export_predictor(p, tmp_path / "a.onnx", frames=FRAMES, progress=False)
    f = OnnxForecaster(tmp_path / "a.onnx")
    assert [i.name for i in f.session.get_inputs()] == ["past", "action"] and f.actions == ["walk", "run"]
    x = _real_windows(10)[:3]
    names = ["walk", "run", ""]  # "": the no-action input, a row of zeros
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the Predictor warns about the unlabelled one
        want = p.predict_features(x, FRAMES, names)
    np.testing.assert_allclose(f.predict(x, names), want, rtol=0, atol=TOL)
    assert np.abs(f.predict(x, ["run"] * 3) - want).max() > 1e-4  # the action changes the forecast
    with pytest.raises(InputError, match="actions must be"):
        f.predict(x, ["jump"] * 3)


def _stochastic(name: str) -> bool:
    return getattr(model_class(name), "stochastic", False)


@pytest.fixture(scope="module", params=[n for n in sorted(BUNDLED) if not _stochastic(n)])
def bundled(request, tmp_path_factory):
    """Each deterministic bundled checkpoint as ONNX of 25 frames (a minute or two each: the
    canonical-pose steps are some 2500 operators), dct_mlp through ``shapecast export``, the
    others through ``export_onnx``."""
    name = request.param
    path = tmp_path_factory.mktemp("bundled") / f"{name}.onnx"
    if name == "dct_mlp":
        code, out = _cli(["export", "--checkpoint", bundled_checkpoint(name), "-o", path, "--frames", 25])
        assert code == 0 and path.is_file() and f"wrote {path}" in out.replace("\n", ""), out
    else:
        export_onnx(bundled_checkpoint(name), path, frames=25, progress=False)
    return name, path


def _cli(args) -> tuple[int, str]:
    """``shapecast ARGS`` in-process -> (exit code, stdout + stderr)."""
    import contextlib
    import io

    from shapecast.cli.main import main

    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):
        try:
            main([str(a) for a in args])
            code = 0
        except SystemExit as e:
            code = e.code or 0
    return code, out.getvalue()


def test_cli_refuses_bad_exports(tmp_path):
    out = tmp_path / "m.onnx"
    for args, problem in [
        (["--checkpoint", tmp_path / "none.pt", "-o", out], "checkpoint not found"),
        (["--checkpoint", bundled_checkpoint("dct_mlp"), "-o", tmp_path / "m.bvh"], "must end in .onnx"),
        (["--checkpoint", bundled_checkpoint("dct_mlp"), "-o", out, "--frames", 0], "frames must be >= 1"),
    ]:
        code, text = _cli(["export", *args])
        assert code == 2 and problem in text and "Traceback" not in text, text
    assert not out.exists()


@pytest.mark.parametrize("name", [n for n in sorted(BUNDLED) if _stochastic(n)])
def test_bundled_samplers_are_refused(name, tmp_path):
    try:
        path = bundled_checkpoint(name)
    except InputError:  # listed before it is trained (test_training_predictor reports it)
        pytest.skip(f"the bundled {name} checkpoint is not in this install yet")
    with pytest.raises(InputError, match="deterministic"):
        export_onnx(path, tmp_path / "s.onnx", progress=False)
    assert not (tmp_path / "s.onnx").exists()


@pytest.mark.slow
def test_bundled_checkpoints_match_predict_features(bundled):
    """Canonical SMPL poses, canonical yaw, the range check and held columns, all in the graph."""
    name, path = bundled
    p = Predictor.load(bundled_checkpoint(name), device="cpu")
    assert p.canonical_smpl and p.canonical_yaw and p.range_check and p.hold_dims
    f = OnnxForecaster(path)
    assert f.meta["canonical_smpl"] == f.meta["canonical_yaw"] == f.meta["range_check"] == "true"
    real = _real_windows(50)
    rand = (
        0.3 * torch.randn(3, 50, 72, generator=torch.Generator().manual_seed(7))
    ).numpy()  # out of the prior's range
    # Real windows held 0.3 rad off in every column: some in range, some partly out (a partial blend).
    offset = real[:8] + 0.3 * np.random.default_rng(0).standard_normal((8, 1, 72)).astype(np.float32)
    for x in (real, rand, offset):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the flagged ones warn, from both
            want = p.predict_features(x, 25)
            got = f.predict(x)
        np.testing.assert_allclose(got, want, rtol=0, atol=TOL)
        # float32 sums of terms of some 100 nats: 1e-4 nats moves the weight by 3e-6
        np.testing.assert_allclose(f.last_range_check.median_nll, p.last_range_check.median_nll, rtol=1e-6, atol=1e-4)
        np.testing.assert_allclose(f.last_range_check.weight, p.last_range_check.weight, rtol=0, atol=TOL)
    # Real motion is in range: the graph equals predict_features with the range check off.
    f.predict(real)
    assert not f.last_range_check.flagged.any()
    np.testing.assert_allclose(
        f.predict(real),
        Predictor.load(bundled_checkpoint(name), device="cpu", range_check=False).predict_features(real, 25),
        rtol=0,
        atol=TOL,
    )
    # The blend is exercised: random poses far out of range (all zero-velocity), the offset ones partly.
    f.predict(rand)
    assert (f.last_range_check.weight == 1).all()
    with pytest.warns(UserWarning, match="outside the pose prior's range"):
        f.predict(offset)
    w = f.last_range_check.weight
    assert (w == 0).any() and ((w > 0) & (w < 1)).any()
