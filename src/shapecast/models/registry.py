"""Models by name: ``@register_model("name")`` on a ``MotionModel`` subclass, ``build_model`` to make one."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from shapecast.models.base import ModelConfig, MotionModel

__all__ = ["register_model", "build_model", "model_class", "available_models"]

_MODELS: dict[str, type[MotionModel]] = {}


def register_model(name: str) -> Callable[[type[MotionModel]], type[MotionModel]]:
    def decorate(cls: type[MotionModel]) -> type[MotionModel]:
        if name in _MODELS and _MODELS[name] is not cls:
            raise ValueError(f"model name {name!r} already registered by {_MODELS[name].__qualname__}")
        cls.name = name
        _MODELS[name] = cls
        return cls

    return decorate


def _load_builtin() -> None:
    # Importing the package registers every built-in model file.
    import shapecast.models  # noqa: F401


def available_models() -> list[str]:
    _load_builtin()
    return sorted(_MODELS)


def model_class(name: str) -> type[MotionModel]:
    _load_builtin()
    try:
        return _MODELS[name]
    except KeyError:
        raise ValueError(f"unknown model {name!r}; available: {', '.join(sorted(_MODELS))}") from None


def build_model(name: str, config: ModelConfig | dict[str, Any] | None = None, **settings: Any) -> MotionModel:
    """Make model ``name`` from a config dataclass, a dict of settings, and/or keyword settings."""
    cls = model_class(name)
    if isinstance(config, ModelConfig):
        values = config.to_dict()
    else:
        values = dict(config or {})
    values.update(settings)
    return cls(cls.config_class.from_dict(values))
