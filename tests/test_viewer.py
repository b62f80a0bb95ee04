"""The browser viewer (``shapecast.rendering.web``, ``shapecast view``, ``evaluate --html``): the
page's data poses the bodies the offscreen renderer draws, the page serves on localhost, and it
loads in headless Chromium and shows the bodies."""

from __future__ import annotations

import base64
import json
import re
import shutil
import subprocess
import threading
import urllib.error
import urllib.request

import numpy as np
import pytest

from shapecast.body.mesh import MannequinBody
from shapecast.data.motion import Motion
from shapecast.data.store import Store
from shapecast.rendering import RenderOptions
from shapecast.rendering.layers import motion_layers
from shapecast.rendering.options import GROUND_TRUTH_COLOUR, MODEL_COLOURS, OBSERVED_COLOUR
from shapecast.rendering.web import SIDE_SPACING_M, ViewerPage, make_server
from shapecast.sample_data import CMU_SMPL

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.fixture(scope="module")
def clip():
    """75 frames of a real walk and a made-up forecast of its last 25 (the observed 50 kept)."""
    with Store(CMU_SMPL) as s:
        gt = s.motion(next(n for n in s.split("test") if "walking" in n)).slice(0, 75)
    rng = np.random.default_rng(0)
    poses = gt.poses.copy()
    poses[50:] += 0.1 * rng.standard_normal((25, 24, 3)).cumsum(0) / 5
    pred = Motion(poses, gt.betas, gt.trans + [0.0, 0.0, 0.3], gt.fps, predicted_from=50, source="pred")
    return gt, pred


def _data(page_html: str) -> dict:
    text = re.search(r'<script id="shapecast-data" type="application/json">(.*?)</script>', page_html, re.S).group(1)
    return json.loads(text)


def _array(data: dict, ref: dict) -> np.ndarray:
    raw = base64.b64decode(data["blobs"][ref["blob"]])
    return np.frombuffer(raw, dtype=np.dtype(ref["dtype"]).newbyteorder("<")).reshape(ref["shape"])


def _skin(data: dict, body: dict, t: int) -> np.ndarray:
    """The viewer script's skinning, written out in numpy: v = sum_k w_k A_k [s, 1]."""
    mesh = body["mesh"]
    rest, ptr, joint, weight = (_array(data, mesh[k]) for k in ("rest", "ptr", "joint", "weight"))
    affine = _array(data, body["affine"])[t].reshape(-1, 3, 4).astype(np.float64)
    rows = np.repeat(np.arange(len(rest)), np.diff(ptr.astype(np.int64)))
    per = np.einsum("kab,kb->ka", affine[joint], np.c_[rest[rows], np.ones(len(rows))])
    out = np.zeros((len(rest), 3))
    np.add.at(out, rows, weight[:, None] * per)
    return out


def test_page_data_poses_the_renderers_bodies(clip):
    gt, pred = clip
    page = ViewerPage()
    page.add(gt, {"model": pred}, RenderOptions())
    data = _data(page.html())
    (scene,) = data["scenes"]
    assert (scene["frames"], scene["observed"], scene["fps"]) == (75, 50, 25.0)
    gt_body, pred_body = scene["bodies"]
    np.testing.assert_allclose(gt_body["colour"], GROUND_TRUTH_COLOUR, atol=1e-4)
    np.testing.assert_allclose(pred_body["colour"], MODEL_COLOURS[0], atol=1e-4)
    np.testing.assert_allclose(data["observed_colour"], OBSERVED_COLOUR, atol=1e-4)
    for body in (gt_body, pred_body):
        np.testing.assert_array_equal(_array(data, body["predicted"]), np.arange(75) >= 50)
    # Skinned in the browser as MannequinBody skins: to float32 round-off.
    mannequin = MannequinBody(gt.betas)
    for body, motion in ((gt_body, gt), (pred_body, pred)):
        for t in (0, 49, 74):
            want = mannequin.vertices(motion.poses[t : t + 1], motion.trans[t : t + 1])[0].numpy()
            np.testing.assert_allclose(_skin(data, body, t), want, atol=2e-5)
    assert gt_body["mesh"]["rest"] == pred_body["mesh"]["rest"]  # one mesh stored for both
    # Side by side: the prediction one spacing to the right of the first camera.
    assert np.linalg.norm(pred_body["offset"]) == pytest.approx(SIDE_SPACING_M) and gt_body["offset"] == [0.0, 0.0, 0.0]
    layers, _ = motion_layers(gt, {"model": pred}, RenderOptions())
    assert scene["floor_y"] == pytest.approx(float(layers[0].vertices(np.arange(75))[0][..., 1].min()))


def test_baked_bodies_and_frame_selection(clip):
    """The skeleton body is sent as per-frame vertices; --frames / --fps pick the renderer's frames."""
    gt, pred = clip
    page = ViewerPage()
    opts = RenderOptions(body="skeleton", frames=slice(10, 70), fps=12.5, layout="overlay")
    page.add(gt, {"model": pred}, opts, title="walk </script><!-- 1")
    data = _data(page.html())
    (scene,) = data["scenes"]
    assert scene["title"] == "walk </script><!-- 1"  # the data cannot end its script early
    assert scene["source_frames"] == list(range(10, 70, 2)) and scene["rate"] == 12.5 and scene["overlay"]
    layers, _ = motion_layers(gt, {"model": pred}, opts)
    for body, layer in zip(scene["bodies"], layers):
        assert body["mesh"]["kind"] == "baked" and body["offset"] == [0.0, 0.0, 0.0]
        verts = _array(data, body["origin"])[:, None] + body["offset_scale"] * _array(data, body["offsets"]).astype(
            np.float64
        )
        want = layer.vertices(np.arange(10, 70, 2))[0].numpy()
        np.testing.assert_allclose(verts, want, atol=body["offset_scale"] + 1e-6)
        np.testing.assert_array_equal(_array(data, body["mesh"]["faces"]).reshape(-1, 3), layer.faces.numpy())


def test_view_cli_writes_a_page_and_refuses_bad_input(clip, tmp_path, run_cli):
    gt, pred = clip
    gt.save(tmp_path / "gt.npz")
    pred.save(tmp_path / "pred.npz")
    code, out = run_cli(
        ["view", tmp_path / "gt.npz", "--compare", f"dct={tmp_path / 'pred.npz'}", "--html", tmp_path / "v.html"]
    )
    assert code == 0 and "wrote" in out, out
    scene = _data((tmp_path / "v.html").read_text())["scenes"][0]
    assert [b["name"] for b in scene["bodies"]] == ["ground truth", "dct"]
    for args, problem in [
        ([tmp_path / "none.npz", "--html", tmp_path / "x.html"], "none.npz"),
        ([tmp_path / "gt.npz", "--html", tmp_path / "x.png"], ".html"),
        ([tmp_path / "gt.npz", "--layout", "grid", "--html", tmp_path / "x.html"], "layout"),
        ([tmp_path / "gt.npz", "--samples", "--html", tmp_path / "x.html"], "gt.npz"),
    ]:
        code, out = run_cli(["view", *args])
        assert code == 2 and problem in out and "Traceback" not in out, out
    assert not (tmp_path / "x.html").exists()


def test_view_samples_shows_each_future_translucent(clip, tmp_path, run_cli):
    from shapecast.data.forecast_samples import save_forecast_samples
    from shapecast.rendering.samples import SAMPLES_ALPHA

    _, forecast = clip
    futures = forecast.poses[50:].reshape(1, 25, 72) + 0.05 * np.random.default_rng(1).standard_normal((4, 25, 72))
    save_forecast_samples(forecast, futures.astype(np.float32), tmp_path / "s.npz")
    code, out = run_cli(["view", tmp_path / "s.npz", "--samples", "--html", tmp_path / "s.html"])
    assert code == 0, out
    data = _data((tmp_path / "s.html").read_text())
    (scene,) = data["scenes"]
    assert scene["overlay"] and scene["observed"] == 50 and len(scene["bodies"]) == 4
    for j, body in enumerate(scene["bodies"]):
        assert body["alpha"] == SAMPLES_ALPHA and body["name"] == "sampled futures"
        np.testing.assert_allclose(body["colour"], MODEL_COLOURS[j], atol=1e-4)
    # Each body is its own future: the same observed frames, different predicted ones.
    first, second = (_skin(data, b, 60) for b in scene["bodies"][:2])
    assert np.abs(first - second).max() > 0.01
    np.testing.assert_allclose(_skin(data, scene["bodies"][0], 10), _skin(data, scene["bodies"][3], 10), atol=1e-6)
    code, out = run_cli(
        ["view", tmp_path / "s.npz", "--samples", "--compare", tmp_path / "s.npz", "--html", tmp_path / "t.html"]
    )
    assert code == 2 and "no --compare" in out


def test_evaluate_html_writes_every_sample_window(tmp_path, run_cli):
    from models_synthetic import write_synthetic_store

    from shapecast.evaluation.protocols import get_protocol

    store = write_synthetic_store(tmp_path / "s.h5")
    protocol = get_protocol("all", 40).at_fps(25.0)
    out = tmp_path / "res"
    code, output = run_cli(
        [
            "evaluate",
            "-d",
            store,
            "-m",
            "constant_velocity",
            "-p",
            "all",
            "--stride",
            "40",
            "-o",
            out,
            "--renders",
            "1",
            "--html",
            "--no-baselines",
        ]
    )
    assert code == 0, output
    data = _data((out / "samples" / "samples.html").read_text())
    assert sorted(s["title"].split()[0] for s in data["scenes"]) == ["jumping", "walking"]  # one window per action
    for scene in data["scenes"]:
        assert [b["name"] for b in scene["bodies"]] == ["ground truth", "constant_velocity"]
        assert (
            scene["observed"] == protocol.observed_frames
            and scene["frames"] == protocol.observed_frames + protocol.predicted_frames
        )
    assert "samples/samples.html" in (out / "report.md").read_text()
    code, output = run_cli(
        ["evaluate", "-d", store, "-m", "zero_velocity", "-o", tmp_path / "r0", "--renders", "0", "--html"]
    )
    assert code == 2 and "--renders" in output


def test_server_serves_the_page_on_localhost(clip):
    page = ViewerPage()
    page.add(clip[0])
    text = page.html()
    server = make_server(text, "127.0.0.1", 0)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        host, port = server.server_address
        assert host == "127.0.0.1"
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/?frame=3", timeout=10) as r:
            assert r.status == 200 and r.read().decode() == text
        with pytest.raises(urllib.error.HTTPError, match="404"):
            urllib.request.urlopen(f"http://127.0.0.1:{port}/data.json", timeout=10)
    finally:
        server.shutdown()
        server.server_close()
        thread.join(5)


def _chromium(url: str, *args: str) -> subprocess.CompletedProcess:
    """Headless Chromium, WebGL on SwiftShader (no GPU), 3 s of virtual time for the page to draw."""
    cmd = [
        CHROMIUM,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--use-angle=swiftshader",
        "--enable-unsafe-swiftshader",
        "--window-size=1000,650",
        "--virtual-time-budget=3000",
        *args,
        url,
    ]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120)


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (.ci/run installs Debian's package)")
def test_page_loads_in_headless_chromium_and_shows_the_bodies(clip, tmp_path):
    from PIL import Image

    gt, pred = clip
    page = ViewerPage()
    page.add(gt, {"model": pred}, RenderOptions())
    path = page.write(tmp_path / "v.html")
    url = f"{path.as_uri()}?frame=60"
    dom = _chromium(url, "--dump-dom").stdout
    assert 'data-ready="1"' in dom and 'data-frame="60"' in dom  # the script ran and drew frame 60
    assert "frame 60 · 2400 ms · predicted +440 ms" in dom
    _chromium(url, f"--screenshot={tmp_path / 'shot.png'}")
    rgb = np.asarray(Image.open(tmp_path / "shot.png").convert("RGB")).astype(int)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    blue = ((b - r) > 50) & (b > g)  # the ground truth's future (GROUND_TRUTH_COLOUR, shaded)
    orange = ((r - b) > 70) & (r > g)  # the prediction (MODEL_COLOURS[0]); floor and sky are grey
    assert blue.sum() > 3000 and orange.sum() > 3000, (blue.sum(), orange.sum())
    # A page that draws nothing would show only the grey floor and sky: none of either colour.
    page_none = tmp_path / "blank.html"
    page_none.write_text(path.read_text().replace('getContext("webgl2"', 'getContext("none"'))
    _chromium(f"{page_none.as_uri()}?frame=60", f"--screenshot={tmp_path / 'blank.png'}")
    blank = np.asarray(Image.open(tmp_path / "blank.png").convert("RGB")).astype(int)
    assert (((blank[..., 2] - blank[..., 0]) > 50) & (blank[..., 2] > blank[..., 1])).sum() < 200
