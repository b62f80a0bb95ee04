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
        p.representation,
        p.fps,
        p.actions,
        p.hold_dims,
        "cpu",
        p.source,
        p.train_config,
        p.canonical_yaw,
        True,
        p.canonical_smpl,
    )
