"""``shapecast view``: a motion (and predictions of it) in 3D in the browser, served on localhost or
written as one self-contained HTML file (``shapecast.rendering.web``)."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console

from shapecast.cli._options import Body, Compare, MotionFile, Observed, Sequence, SmplModel
from shapecast.cli.render import _compared, _frames, _read

_out = Console()


def register(app: typer.Typer) -> None:
    @app.command("view")
    def view(
        motion: MotionFile,
        compare: Compare = None,
        samples: bool = typer.Option(
            False,
            "--samples",
            help="MOTION is a file of shapecast predict --samples K: show its K futures as translucent bodies.",
        ),
        body: Body = "mannequin",
        smpl_model: SmplModel = None,
        layout: str = typer.Option(
            "side", "--layout", help="side (each body beside the last) or overlay (all in one place)."
        ),
        fps: float = typer.Option(None, "--fps", help="Playback frame rate (frames are skipped to reach it)."),
        frames: str = typer.Option(None, "--frames", help="Only frames START:STOP of the ground truth."),
        observed: Observed = None,
        sequence: Sequence = None,
        html: Path = typer.Option(
            None, "--html", help="Write the page to this .html file (opens from disk) instead of serving it."
        ),
        host: str = typer.Option("127.0.0.1", "--host", help="Address to serve on (default: this machine only)."),
        port: int = typer.Option(8765, "--port", help="Port to serve on (0: any free one)."),
    ) -> None:
        """Show MOTION (with --compare predictions) in 3D: play and scrub the timeline, orbit, zoom
        and pan; observed frames grey-blue, ground truth and predictions in their colours."""
        from shapecast.errors import InputError
        from shapecast.rendering import RenderOptions
        from shapecast.rendering.web import ViewerPage, make_server

        options = RenderOptions(
            fps=fps,
            frames=_frames(frames),
            body=body,
            smpl_model=smpl_model,
            layout=layout,
            observed_frames=observed,
            progress=False,
        )
        page = ViewerPage(f"shapecast view: {motion.name}")
        if samples:
            from shapecast.data.forecast_samples import read_forecast_samples

            if compare:
                raise InputError("--samples shows one file's futures; it takes no --compare", motion)
            page.add_samples(read_forecast_samples(motion)[1], options, title=f"{motion.name}: sampled futures")
        else:
            page.add(_read(motion, sequence), _compared(compare), options, title=motion.name)
        if html is not None:
            _out.print(f"wrote {page.write(html)}")
            return
        server = make_server(page.html(), host, port)
        url = f"http://{host}:{server.server_address[1]}/"
        _out.print(f"serving {motion.name} at {url} (Ctrl-C to stop)", highlight=False)
        try:
            server.serve_forever()
        except KeyboardInterrupt:
            pass
        finally:
            server.server_close()
