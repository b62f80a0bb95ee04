"""The bundled sample datasets (see docs/data.md).

``CMU_SMPL``: CMU motion capture retargeted to SMPL by shapecast. The data used in this project was
obtained from mocap.cs.cmu.edu. The database was created with funding from NSF EIA-0196217.

``VIDEO_SMPL``: SMPL motion fitted by shapecast's video pipeline to two real videos of the
TensorFlow.js models repository (Apache License 2.0; the store's acknowledgement and licence_text).
"""

from pathlib import Path

CMU_SMPL = Path(__file__).resolve().parent / "cmu_smpl.h5"
VIDEO_SMPL = Path(__file__).resolve().parent / "video_smpl.h5"
