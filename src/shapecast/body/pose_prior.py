"""A Gaussian-mixture prior on SMPL body poses (the kind SMPLify fits to CMU mocap): which
combinations of joint rotations people take.

The mixture lives on the local axis-angle of the body joints 1-21 (``PRIOR_JOINTS``; not the root,
whose orientation is free, nor the hand joints 22/23, which bodies from video barely observe).
``nll`` is the max-mixture negative log-likelihood, min_k [-log w_k - log N(x | mu_k, Sigma_k)],
as SMPLify: a smooth, cheap penalty whose minimum is at the commonest poses. ``fit_pose_prior``
estimates it by EM (scikit-learn) from a store's sequences; the bundled one
(``checkpoints/pose_prior_cmu_smpl.npz``, built by ``make pose-prior``) from the train split of the
bundled CMU -> SMPL sample, with the settings saved beside it (``.yaml``). A covariance floor
(``reg_covar``, rad^2) keeps axes that the training data hold still (the retargeted CMU data have
no elbow twist and fixed toes) from becoming hard constraints.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from shapecast.errors import InputError

PRIOR_JOINTS = tuple(range(1, 22))
BUNDLED_POSE_PRIOR = Path(__file__).resolve().parents[1] / "checkpoints" / "pose_prior_cmu_smpl.npz"


@dataclass(frozen=True)
class PosePrior:
    """weights (K,), means (K, D), covariances (K, D, D) with D = 3 * len(PRIOR_JOINTS)."""

    weights: np.ndarray
    means: np.ndarray
    covariances: np.ndarray

    @property
    def num_components(self) -> int:
        return int(self.weights.shape[0])

    def nll(self, poses: torch.Tensor) -> torch.Tensor:
        """poses (..., 24, 3) local axis-angle -> (...) max-mixture negative log-likelihood (nats)."""
        return self.nll_function(poses.device, poses.dtype)(poses)

    def whitened(self, order: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The mixture as its nll reads it, float64: cols (D,) int64 each dimension's index into a
        (72,) pose, whiten (K, D, D) L_k^-1 (lower triangular; L_k the Cholesky factor of Sigma_k:
        |L_k^-1 (x - mu_k)|^2 is the Mahalanobis distance), means (K, D) and const (K,)
        -log w_k + 0.5 log det(2 pi Sigma_k), the component's cost at its own mean. ``order`` (D,):
        the dimensions permuted (the same nll; the compiled kernels want some dimensions first)."""
        cols = np.array([3 * j + k for j in PRIOR_JOINTS for k in range(3)], np.int64)
        order = np.arange(len(cols)) if order is None else np.asarray(order)
        chol = torch.linalg.cholesky(torch.as_tensor(self.covariances[:, order][:, :, order], dtype=torch.float64))
        const = -torch.log(torch.as_tensor(self.weights, dtype=torch.float64)) + torch.log(
            torch.diagonal(chol, dim1=-2, dim2=-1)
        ).sum(-1)
        const = const + 0.5 * len(cols) * math.log(2 * math.pi)
        whiten = torch.tril(torch.linalg.inv(chol))
        return cols[order], whiten.numpy(), np.asarray(self.means, np.float64)[:, order], const.numpy()

    def nll_function(
        self, device: torch.device | str = "cpu", dtype: torch.dtype = torch.float32
    ) -> Callable[[torch.Tensor], torch.Tensor]:
        """``nll`` with the mixture's tensors made once, on ``device`` (for use inside a loop)."""
        _, whiten, means, const = (torch.as_tensor(a, device=device) for a in self.whitened())
        whiten, means, const = whiten.to(dtype), means.to(dtype), const.to(dtype)
        joints = list(PRIOR_JOINTS)

        def nll(poses: torch.Tensor) -> torch.Tensor:
            x = poses[..., joints, :].flatten(-2)[..., None, :] - means  # (..., K, D)
            z = torch.einsum("kij,...kj->...ki", whiten, x)
            return (0.5 * (z**2).sum(-1) + const).amin(dim=-1)

        return nll

    def save(self, path: str | Path) -> None:
        from shapecast.fileio import atomic_path

        with atomic_path(path) as tmp:
            np.savez(tmp, weights=self.weights, means=self.means, covariances=self.covariances)

    @classmethod
    def load(cls, path: str | Path | None = None) -> PosePrior:
        """The prior saved at ``path`` (default: the bundled one)."""
        from shapecast.fileio import read_npz

        path = Path(path) if path else BUNDLED_POSE_PRIOR
        if not path.is_file():
            raise InputError("pose prior not found", path)
        z = read_npz(path, ("weights", "means", "covariances"), "pose prior")
        try:
            prior = cls(weights=z["weights"], means=z["means"], covariances=z["covariances"])
        except (ValueError, KeyError, IndexError, TypeError, AttributeError) as e:
            raise InputError(f"not a pose prior (.npz with weights, means, covariances): {e}", path) from None
        d = 3 * len(PRIOR_JOINTS)
        k = prior.num_components
        if prior.means.shape != (k, d) or prior.covariances.shape != (k, d, d):
            raise InputError(
                f"pose prior must have means (K, {d}) and covariances (K, {d}, {d}), got {prior.means.shape} and "
                f"{prior.covariances.shape}",
                path,
            )
        return prior


def fit_pose_prior(poses: np.ndarray, components: int = 8, reg_covar: float = 0.04, seed: int = 0) -> PosePrior:
    """poses (N, 24, 3) local axis-angle -> the mixture fitted by EM (full covariances)."""
    from sklearn.mixture import GaussianMixture

    x = np.asarray(poses, np.float64)[:, list(PRIOR_JOINTS)].reshape(len(poses), -1)
    gmm = GaussianMixture(
        components, covariance_type="full", reg_covar=reg_covar, random_state=seed, max_iter=500, n_init=3
    ).fit(x)
    return PosePrior(weights=gmm.weights_, means=gmm.means_, covariances=gmm.covariances_)
