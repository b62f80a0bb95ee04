"""The bundled checkpoints as tests need them beside their own form."""

from __future__ import annotations

from shapecast.forecast.predictor import Predictor, bundled_checkpoint
from shapecast.models import build_model


def without_the_floor(name: str) -> Predictor:
    """The bundled checkpoint's network without its physics floor: the network's output is the whole
    forecast, and the range check falls back towards zero-velocity."""
    p = Predictor.load(bundled_checkpoint(name), device="cpu")
    assert p.model.floor is not None  # the bundled recipes stand on the floor
    model = build_model(p.model.name, {**p.model.config.to_dict(), "physics_floor": False})
    missing, unexpected = model.load_state_dict(p.model.state_dict(), strict=False)
    assert not missing and unexpected and all(k.startswith("floor.") for k in unexpected)
    return Predictor(
        model,
        p.mean,
        p.std,
        representation=p.representation,
        fps=p.fps,
        actions=p.actions,
        hold_dims=p.hold_dims,
        device="cpu",
        source=p.source,
        train_config=p.train_config,
        canonical_yaw=p.canonical_yaw,
        range_check=True,
        canonical_smpl=p.canonical_smpl,
    )
