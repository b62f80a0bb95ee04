"""The Gaussian-mixture pose prior: its likelihood against scipy, the bundled prior on real poses,
EM on samples of a known Gaussian, and the command that builds it."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.stats import multivariate_normal

from shapecast.body.pose_prior import BUNDLED_POSE_PRIOR, PRIOR_JOINTS, PosePrior, fit_pose_prior
from shapecast.data.store import Store
from shapecast.errors import InputError
from shapecast.sample_data import CMU_SMPL

D = 3 * len(PRIOR_JOINTS)


def _random_mixture(k: int, seed: int = 0) -> PosePrior:
    rng = np.random.default_rng(seed)
    a = rng.normal(0, 0.2, (k, D, D))
    cov = a @ a.transpose(0, 2, 1) / D + 0.01 * np.eye(D)
    w = rng.uniform(0.5, 1.5, k)
    return PosePrior(weights=w / w.sum(), means=rng.normal(0, 0.3, (k, D)), covariances=cov)


def test_nll_is_the_max_mixture_negative_log_likelihood_scipy_gives():
    prior = _random_mixture(3)
    poses = np.random.default_rng(1).normal(0, 0.3, (6, 24, 3))
    x = poses[:, list(PRIOR_JOINTS)].reshape(6, D)
    expected = np.min(
        [
            -np.log(w) - multivariate_normal(m, c).logpdf(x)
            for w, m, c in zip(prior.weights, prior.means, prior.covariances)
        ],
        axis=0,
    )
    got = prior.nll(torch.as_tensor(poses, dtype=torch.float64)).numpy()
    np.testing.assert_allclose(got, expected, rtol=1e-9)
    # Root and hand joints are not the prior's business.
    other = poses.copy()
    other[:, [0, 22, 23]] += 1.0
    np.testing.assert_allclose(prior.nll(torch.as_tensor(other)).numpy(), expected, rtol=1e-9)


def test_nll_has_gradients_and_batches():
    prior = _random_mixture(2)
    poses = torch.zeros(4, 5, 24, 3, requires_grad=True)
    out = prior.nll(poses)
    assert out.shape == (4, 5)
    out.sum().backward()
    assert torch.isfinite(poses.grad).all() and poses.grad[..., list(PRIOR_JOINTS), :].abs().sum() > 0


def test_em_recovers_a_known_gaussian():
    truth = _random_mixture(1, seed=3)
    rng = np.random.default_rng(4)
    x = rng.multivariate_normal(truth.means[0], truth.covariances[0], size=20000)
    poses = np.zeros((len(x), 24, 3))
    poses[:, list(PRIOR_JOINTS)] = x.reshape(-1, len(PRIOR_JOINTS), 3)
    fitted = fit_pose_prior(poses, components=1, reg_covar=1e-6)
    np.testing.assert_allclose(fitted.means[0], truth.means[0], atol=0.02)
    np.testing.assert_allclose(fitted.covariances[0], truth.covariances[0], atol=0.02)


def test_bundled_prior_prefers_held_out_real_poses():
    """Trained on the sample's train split only: the test split's real poses score far better
    than the same poses with their joints shuffled between frames or jittered."""
    prior = PosePrior.load()
    assert prior.means.shape == (prior.num_components, D)
    with Store(CMU_SMPL) as s:
        poses = np.concatenate([s.features(n).reshape(-1, 24, 3) for n in s.sequence_names("test")])
    rng = np.random.default_rng(0)
    real = torch.as_tensor(poses[::10], dtype=torch.float32)
    jittered = real + torch.as_tensor(rng.normal(0, 0.3, real.shape), dtype=torch.float32)
    shuffled = real.clone()
    for j in PRIOR_JOINTS:
        shuffled[:, j] = real[torch.as_tensor(rng.permutation(len(real))), j]
    nll = {k: float(prior.nll(v).median()) for k, v in (("real", real), ("jittered", jittered), ("shuffled", shuffled))}
    assert nll["real"] + 10 < nll["shuffled"] < nll["jittered"], nll


def test_load_rejects_foreign_files(tmp_path):
    text = tmp_path / "p.npz"
    text.write_text("not numpy")
    with pytest.raises(InputError, match="p.npz"):
        PosePrior.load(text)
    wrong = tmp_path / "w.npz"
    np.savez(wrong, weights=np.ones(1), means=np.zeros((1, 5)), covariances=np.ones((1, 5, 5)))
    with pytest.raises(InputError, match="means"):
        PosePrior.load(wrong)
    missing = tmp_path / "m.npz"
    np.savez(missing, weights=np.ones(1))
    with pytest.raises(InputError, match="m.npz"):
        PosePrior.load(missing)


def test_build_command_writes_prior_and_settings(run_cli, tmp_path):
    out = tmp_path / "prior.npz"
    code, log = run_cli(["build-pose-prior", "--split", "test", "--components", "2", "-o", out])
    assert code == 0, log
    prior = PosePrior.load(out)
    assert prior.num_components == 2
    settings = out.with_suffix(".yaml").read_text()
    assert "split: test" in settings and "components: 2" in settings
    assert sorted(p.name for p in tmp_path.iterdir()) == ["prior.npz", "prior.yaml"]


def test_bundled_prior_is_the_one_make_pose_prior_builds(tmp_path, run_cli):
    out = tmp_path / "again.npz"
    code, log = run_cli(["build-pose-prior", "-o", out])
    assert code == 0, log
    a, b = PosePrior.load(out), PosePrior.load(BUNDLED_POSE_PRIOR)
    np.testing.assert_allclose(a.means, b.means, atol=1e-6)
    np.testing.assert_allclose(a.weights, b.weights, atol=1e-6)
