"""``shapecast build-pose-prior``: fit the Gaussian-mixture pose prior the video fit uses."""

from __future__ import annotations

from pathlib import Path

import typer

from shapecast.body.pose_prior import BUNDLED_POSE_PRIOR
from shapecast.sample_data import CMU_SMPL


def build_pose_prior_command(
    store: Path = typer.Option(CMU_SMPL, "--store", help="Store whose poses it learns (default: the bundled sample)."),
    split: str = typer.Option("train", "--split", help="Split of the store to use."),
    output: Path = typer.Option(
        BUNDLED_POSE_PRIOR,
        "-o",
        "--output",
        help="Prior .npz to write (default: the bundled one); settings go to <stem>.yaml.",
    ),
    components: int = typer.Option(8, "--components", help="Gaussians in the mixture."),
    reg_covar: float = typer.Option(0.04, "--reg-covar", help="Variance floor added to every covariance (rad^2)."),
    seed: int = typer.Option(0, "--seed"),
) -> None:
    """Fit the SMPL body-pose prior (Gaussian mixture, EM) to a store's sequences (make pose-prior)."""
    import numpy as np
    import yaml

    from shapecast.body.pose_prior import fit_pose_prior
    from shapecast.data.store import Store
    from shapecast.errors import InputError
    from shapecast.fileio import atomic_write_text

    if output.suffix != ".npz":
        raise InputError("output must be an .npz file", output)
    if components < 1 or not reg_covar > 0:
        raise InputError(f"--components must be >= 1 and --reg-covar > 0, got {components} and {reg_covar}")
    with Store(store) as s:
        if not s.is_smpl:
            raise InputError(f"a pose prior needs an SMPL store, this one is {s.representation}", store)
        names = s.sequence_names(split)
        if not names:
            raise InputError(f"no sequences in split {split!r}", store)
        x = np.concatenate([s.features(n).reshape(-1, 24, 3) for n in names])
    if not np.isfinite(x).all():
        raise InputError(f"split {split!r} has non-finite poses", store)
    if len(x) < components * 10:
        raise InputError(f"{len(x)} frames are too few for {components} components", store)
    prior = fit_pose_prior(x, components=components, reg_covar=reg_covar, seed=seed)
    prior.save(output)
    settings = {
        "store": "bundled sample (sample_data/cmu_smpl.h5)" if store == CMU_SMPL else str(store),
        "split": split,
        "sequences": len(names),
        "frames": int(len(x)),
        "components": components,
        "reg_covar": reg_covar,
        "seed": seed,
    }
    atomic_write_text(output.with_suffix(".yaml"), yaml.safe_dump(settings, sort_keys=False))
    print(
        f"wrote {output} ({components} components from {len(x)} frames of {len(names)} {split} sequences) and "
        f"{output.with_suffix('.yaml')}"
    )


def register(app: typer.Typer) -> None:
    app.command("build-pose-prior", help="Fit the SMPL body-pose prior used by the video fit (make pose-prior).")(
        build_pose_prior_command
    )
