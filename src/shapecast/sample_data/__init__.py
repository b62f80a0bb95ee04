"""The bundled sample dataset: CMU motion capture retargeted to SMPL by shapecast (see docs/data.md).

The data used in this project was obtained from mocap.cs.cmu.edu. The database was created with
funding from NSF EIA-0196217.
"""

from pathlib import Path

CMU_SMPL = Path(__file__).resolve().parent / "cmu_smpl.h5"
