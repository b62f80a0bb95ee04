"""The dataset kinds of ``shapecast pack``, one module each: importing this package registers them
with ``shapecast.data.packing.register_pack_kind`` (``pack_kinds`` and ``get_pack_kind`` do). A new
kind is a module here that registers its ``PackKind``, imported below (docs/architecture.md)."""

from shapecast.data.packs import amass, cmu, h36m, thesis  # noqa: F401
