"""Motions as a 3D page for the browser (``shapecast view``, ``shapecast evaluate --html``): one
self-contained HTML file, drawn by WebGL2 in a small script of its own (``web_viewer.js``, no
library) with the data embedded, so it opens from disk without a server or a download.

It shows what the offscreen renderer draws (``clip_layers``): the same bodies (the mannequin, the
user's SMPL or a skeleton: ``RenderOptions.body``), ground truth and predictions in their colours,
observed frames grey-blue (``OBSERVED_COLOUR``), side by side or overlaid, the camera
``azimuth_deg`` to the left of the ground truth's facing; plus a timeline to play and scrub
(observed frames grey on its track, predicted in the ground truth's colour), a legend to show and
hide bodies, orbit (drag), zoom (wheel) and pan (right or shift drag). ``page.html?frame=N`` opens
paused at frame N.

Sizes: the mannequin (24k vertices) is skinned in the browser from its rest mesh (sent once per
body shape, ~1 MB) and 54 joint transforms per frame (2.6 kB); SMPL and skeleton bodies are baked,
per-frame vertices as int16 offsets from their centroid (6890 x 6 bytes per SMPL frame).
"""

from __future__ import annotations

import base64
import hashlib
import html
import json
from collections.abc import Mapping, Sequence
from dataclasses import replace
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import numpy as np

from shapecast.data.motion import Motion, MotionBase
from shapecast.errors import InputError
from shapecast.fileio import atomic_path
from shapecast.rendering.layers import _mannequin
from shapecast.rendering.options import MODEL_COLOURS, OBSERVED_COLOUR, RenderOptions
from shapecast.rendering.render import clip_layers
from shapecast.rendering.samples import SAMPLES_ALPHA, checked_samples
from shapecast.rendering.scene import BACKGROUND_BOTTOM, BACKGROUND_TOP, FLOOR_DARK, FLOOR_LIGHT
from shapecast.rendering.timeline import aligned, output_frames

__all__ = ["ViewerPage", "make_server", "SIDE_SPACING_M"]

SIDE_SPACING_M = 1.2  # layout "side": each body this far to the right of the one before
_SCRIPT = Path(__file__).with_name("web_viewer.js")


class ViewerPage:
    """A page of clips: ``add`` one motion with its predictions, ``add_samples`` sampled futures;
    ``html()`` the page, ``write(path)`` it to a file. Arrays are stored once however many clips
    use them (the mannequin of one shape, say)."""

    def __init__(self, title: str = "shapecast", autoplay: bool = True):
        self.title = title
        self.autoplay = autoplay
        self.scenes: list[dict] = []
        self._blobs: list[str] = []
        self._blob_ids: dict[bytes, int] = {}

    def _ref(self, a: np.ndarray) -> dict:
        """A numeric array as a reference into the page's blobs (base64, little endian)."""
        a = np.ascontiguousarray(a)
        raw = a.astype(a.dtype.newbyteorder("<"), copy=False).tobytes()
        key = hashlib.sha1(raw).digest() + str(a.dtype).encode()
        if key not in self._blob_ids:
            self._blob_ids[key] = len(self._blobs)
            self._blobs.append(base64.b64encode(raw).decode("ascii"))
        return {"blob": self._blob_ids[key], "dtype": str(a.dtype), "shape": list(a.shape)}

    def add(
        self,
        ground_truth: MotionBase,
        predictions: Mapping[str, MotionBase] | None = None,
        options: RenderOptions | None = None,
        title: str | None = None,
    ) -> None:
        """A clip of ``ground_truth`` with ``predictions`` (as ``render_motion`` takes them)."""
        opts = options or RenderOptions()
        if opts.layout not in ("side", "overlay"):
            raise InputError(f"layout must be 'side' or 'overlay', got {opts.layout!r}")
        predictions = dict(predictions or {})
        layers, n_obs = clip_layers(ground_truth, predictions, opts)
        motions = None
        if ground_truth.representation == Motion.representation and opts.body == "mannequin":
            motions = [ground_truth] + [aligned(ground_truth, p, name, n_obs)[0] for name, p in predictions.items()]
        offsets = [j * (opts.layout == "side") for j in range(len(layers))]
        self._add_scene(
            layers, motions, offsets, n_obs, ground_truth, opts, title, overlay=opts.layout == "overlay", alpha=1.0
        )

    def add_samples(
        self, samples: Sequence[MotionBase], options: RenderOptions | None = None, title: str | None = None
    ) -> None:
        """K sampled futures of one motion (``render_samples`` takes the same): one translucent
        body each from the first predicted frame on, one opaque body before it."""
        opts = options or RenderOptions()
        samples = checked_samples(samples)
        first = samples[0]
        n_obs = opts.observed_frames if opts.observed_frames is not None else first.predicted_from
        rest = {f"sample {j}": s for j, s in enumerate(samples[1:], start=1)}
        layers, n_obs = clip_layers(first, rest, replace(opts, observed_frames=n_obs))
        for j, layer in enumerate(layers):
            layer.name, layer.colour = "sampled futures", MODEL_COLOURS[j % len(MODEL_COLOURS)]
        motions = samples if first.representation == Motion.representation and opts.body == "mannequin" else None
        self._add_scene(
            layers,
            motions,
            [0] * len(layers),
            n_obs,
            first,
            opts,
            title or f"{len(samples)} sampled futures",
            overlay=True,
            alpha=SAMPLES_ALPHA,
        )

    def _add_scene(
        self,
        layers,
        motions,
        offsets,
        n_obs,
        reference: MotionBase,
        opts: RenderOptions,
        title,
        overlay: bool,
        alpha: float,
    ) -> None:
        idx, rate = output_frames(reference.num_frames, reference.fps, opts.fps, opts.frames, None)
        facing = np.asarray(layers[0].facing, np.float64)
        # Side by side along the first camera's right: it stands azimuth_deg to the left of the facing.
        azimuth = np.arctan2(facing[0], facing[2]) + np.deg2rad(opts.azimuth_deg)
        side = np.array([np.cos(azimuth), 0.0, -np.sin(azimuth)])
        bodies, floor_y = [], np.inf
        for j, layer in enumerate(layers):
            verts = layer.vertices(idx)[0].cpu().numpy()  # (T, V, 3)
            if j == 0:
                floor_y = float(verts[..., 1].min())
            body = {
                "name": layer.name,
                "colour": _rgb(layer.colour),
                "observed_colour": _rgb(OBSERVED_COLOUR),
                "alpha": alpha,
                "offset": (offsets[j] * SIDE_SPACING_M * side).tolist(),
                "predicted": self._ref(layer.predicted[idx].astype(np.uint8)),
                "root": self._ref(verts.mean(axis=1).astype(np.float32)),
            }
            body.update(
                self._skinned(motions[j], idx) if motions is not None else self._baked(verts, layer.faces.cpu().numpy())
            )
            bodies.append(body)
        self.scenes.append(
            {
                "title": title or reference.source and Path(reference.source).name or "motion",
                "fps": float(reference.fps),
                "rate": float(rate),
                "source_frames": idx.tolist(),
                "frames": int(len(idx)),
                "observed": None if n_obs is None else int(n_obs),
                "floor_y": floor_y,
                "facing": facing.tolist(),
                "azimuth_deg": float(opts.azimuth_deg),
                "overlay": overlay,
                "bodies": bodies,
            }
        )

    def _skinned(self, motion: Motion, idx: np.ndarray) -> dict:
        """The mannequin of the motion's betas, skinned in the browser as ``MannequinBody`` skins it."""
        body = _mannequin(tuple(np.asarray(motion.betas, np.float32).reshape(-1).tolist()), "cpu")[0]
        affine = body.skin_affine(motion.poses[idx], motion.trans[idx])  # (T, J, 3, 4)
        skin = body.skin
        mesh = {
            "kind": "skinned",
            "faces": self._ref(_index_array(body.faces.cpu().numpy(), body.num_vertices)),
            "rest": self._ref(skin.rest.astype(np.float32)),
            "ptr": self._ref(skin.ptr.astype(np.uint32)),
            "joint": self._ref(skin.joint.astype(np.uint8 if affine.shape[1] <= 256 else np.uint16)),
            "weight": self._ref(skin.weight.astype(np.float32)),
        }
        return {"mesh": mesh, "affine": self._ref(affine.reshape(len(idx), -1, 12))}

    def _baked(self, verts: np.ndarray, faces: np.ndarray) -> dict:
        """Per-frame vertices (T, V, 3) as int16 offsets from each frame's centroid."""
        origin = verts.mean(axis=1, keepdims=True)
        rel = verts - origin
        scale = max(float(np.abs(rel).max()), 1e-6) / 32767.0
        return {
            "mesh": {"kind": "baked", "faces": self._ref(_index_array(faces, verts.shape[1]))},
            "origin": self._ref(origin[:, 0].astype(np.float32)),
            "offsets": self._ref(np.round(rel / scale).astype(np.int16)),
            "offset_scale": scale,
        }

    def html(self) -> str:
        """The page: markup, the viewer script and the data, in one string."""
        if not self.scenes:
            raise InputError("the page has no clip to show")
        data = {
            "blobs": self._blobs,
            "scenes": self.scenes,
            "autoplay": self.autoplay,
            "observed_colour": _rgb(OBSERVED_COLOUR),
            "floor_light": _rgb(FLOOR_LIGHT),
            "floor_dark": _rgb(FLOOR_DARK),
            "background_bottom": _rgb(BACKGROUND_BOTTOM),
        }
        # "<" only inside JSON strings, escaped there: no "</script>" or "<!--" can end the script early.
        payload = json.dumps(data, separators=(",", ":")).replace("<", "\\u003c")
        return _PAGE.format(
            title=html.escape(self.title),
            top=_css(BACKGROUND_TOP),
            bottom=_css(BACKGROUND_BOTTOM),
            data=payload,
            script=_SCRIPT.read_text(),
        )

    def write(self, path: str | Path) -> Path:
        path = Path(path)
        if path.suffix.lower() not in (".html", ".htm"):
            raise InputError("the page must be written to a .html file", path)
        text = self.html()
        with atomic_path(path) as tmp:
            tmp.write_text(text, encoding="utf-8")
        return path


def _index_array(faces: np.ndarray, num_vertices: int) -> np.ndarray:
    """Triangle indices as uint16 where they fit (half the bytes), else uint32."""
    return faces.astype(np.uint16 if num_vertices <= 65535 else np.uint32).reshape(-1)


def _rgb(c) -> list[float]:
    return [round(float(x), 4) for x in np.asarray(c).reshape(3)]


def _css(c) -> str:
    return "rgb({})".format(",".join(str(round(255 * float(x))) for x in c))


def make_server(page_html: str, host: str = "127.0.0.1", port: int = 8765) -> ThreadingHTTPServer:
    """An HTTP server of the page at ``/`` (``serve_forever`` to run it; port 0: any free port)."""
    body = page_html.encode("utf-8")

    class Handler(BaseHTTPRequestHandler):
        def do_GET(self):
            if self.path.split("?")[0] not in ("/", "/index.html"):
                self.send_error(404)
                return
            self.send_response(200)
            self.send_header("Content-Type", "text/html; charset=utf-8")
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, *args):  # one line per request would bury the URL
            pass

    try:
        return ThreadingHTTPServer((host, port), Handler)
    except OSError as e:
        raise InputError(
            f"cannot serve on {host}:{port} ({e.strerror or e}); choose another --port or --host"
        ) from None


_PAGE = """<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{title}</title>
<style>
  html, body {{ margin: 0; height: 100%; overflow: hidden; font: 14px system-ui, sans-serif; color: #223; }}
  body {{ background: linear-gradient({top}, {bottom}); }}
  #view {{ position: absolute; inset: 0; width: 100%; height: 100%; display: block; touch-action: none; }}
  .panel {{ position: absolute; background: rgba(255, 255, 255, 0.82); border-radius: 6px; padding: 8px 10px; }}
  #top {{ top: 10px; left: 10px; max-width: 40%; }}
  #title {{ font-weight: 600; margin-bottom: 4px; }}
  #legend label {{ display: flex; align-items: center; gap: 6px; margin: 2px 0; }}
  .swatch {{ width: 12px; height: 12px; border-radius: 3px; display: inline-block; }}
  #bar {{ left: 10px; right: 10px; bottom: 10px; display: flex; align-items: center; gap: 10px; }}
  #timeline {{ flex: 1; height: 8px; border-radius: 4px; -webkit-appearance: none; appearance: none; }}
  #timeline::-webkit-slider-thumb {{ -webkit-appearance: none; width: 14px; height: 18px; \
border-radius: 3px; background: #223; }}
  #status {{ min-width: 270px; font-variant-numeric: tabular-nums; font-weight: 600; }}
  button {{ width: 36px; }}
</style>
</head>
<body>
<canvas id="view"></canvas>
<div class="panel" id="top"><div id="title"></div><select id="scenes"></select><div id="legend"></div>
<label><input type="checkbox" id="follow" checked> follow</label></div>
<div class="panel" id="bar"><button id="play" title="play / pause (space)">&#10074;&#10074;</button>
<input type="range" id="timeline" min="0" value="0" step="1" title="scrub (arrow keys: one frame)">
<span id="status"></span>
<select id="speed" title="playback speed"><option value="0.25">0.25x</option><option value="0.5">0.5x</option>\
<option value="1" selected>1x</option><option value="2">2x</option></select></div>
<script id="shapecast-data" type="application/json">{data}</script>
<script>
{script}
</script>
</body>
</html>
"""
