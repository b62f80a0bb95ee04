"""Resampling and training windows (cropping, subsampling, input types, determinism)."""

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation, Slerp

from shapecast.data.motion import Motion
from shapecast.data.representation import get_representation
from shapecast.data.resample import integer_step, resample, resample_features
from shapecast.data.store import StoreWriter
from shapecast.data.windows import WindowBatchSampler, WindowDataset, window_span
from shapecast.errors import InputError
from shapecast.models.full_sequence import make_full_input


def test_integer_ratio_keeps_every_kth_frame():
    assert integer_step(50, 25) == 2 and integer_step(120, 30) == 4 and integer_step(120, 25) is None
    rng = np.random.default_rng(0)
    m = Motion(rng.normal(0, 0.3, (11, 24, 3)), trans=rng.normal(0, 1, (11, 3)), fps=50)
    r = resample(m, 25)
    np.testing.assert_array_equal(r.poses, m.poses[::2])
    np.testing.assert_array_equal(r.trans, m.trans[::2])
    assert r.fps == 25 and r.num_frames == 6


def test_non_integer_ratio_slerps_rotations_and_lerps_translation():
    rng = np.random.default_rng(1)
    t_src = 37
    rots = Rotation.random(t_src * 24, random_state=2).as_rotvec().reshape(t_src, 24, 3) * 0.5
    trans = rng.normal(0, 1, (t_src, 3))
    m = Motion(rots, trans=trans, fps=120)
    r = resample(m, 25)
    times = np.arange(r.num_frames) / 25
    assert r.num_frames == int((t_src - 1) / 120 * 25) + 1 and times[-1] <= (t_src - 1) / 120
    src_times = np.arange(t_src) / 120
    for j in (0, 7, 23):
        ref = Slerp(src_times, Rotation.from_rotvec(m.poses[:, j].astype(np.float64)))(times)
        got = Rotation.from_rotvec(r.poses[:, j].astype(np.float64))
        assert np.all((ref.inv() * got).magnitude() < 1e-5)
    for c in range(3):
        np.testing.assert_allclose(r.trans[:, c], np.interp(times, src_times, m.trans[:, c]), atol=1e-5)
    # a constant-speed turn stays exactly on its trajectory when upsampled
    axis = np.array([0.0, 0.6, 0.8])
    turn = Motion(np.zeros((5, 24, 3)) + (0.3 * np.arange(5))[:, None, None] * axis, fps=10)
    up = resample(turn, 30)
    np.testing.assert_allclose(up.poses[:, 3], (0.1 * np.arange(13))[:, None] * axis, atol=1e-6)


def test_feature_resampling_keeps_translation_linear_for_text_layouts():
    rep = get_representation("h36m99")
    f = np.zeros((7, 99), np.float32)
    f[:, 0] = np.arange(7) * 10.0  # mm, linear in time
    f[:, 6:9] = np.linspace(0, 1, 7)[:, None] * np.array([0.0, 0.0, 1.0])
    out = resample_features(f, rep, 50, 20)
    np.testing.assert_allclose(out[:, 0], np.arange(len(out)) * 25.0, atol=1e-4)
    np.testing.assert_allclose(out[:, 8], np.arange(len(out)) * 2.5 / 6, atol=1e-5)


def _index_store(path, lengths=(200, 60, 20), splits=("train", "train", "train")):
    """smpl72 store whose column 10 is the frame index and column 11 the sequence number."""
    with StoreWriter(path, kind="amass", representation="smpl72", fps=25, compression="none") as w:
        for i, (t, split) in enumerate(zip(lengths, splits)):
            f = np.full((t, 72), 0.1, np.float32)
            f[:, 10] = np.arange(t)
            f[:, 11] = i
            f[:, 0:3] = 0.5 + i  # root orientation
            w.add(f"seq{i}", f, betas=np.full(10, i), split=split, action=f"act{i % 2}")
        w.finish()
    return path


def test_make_full_input_types():
    past = torch.arange(2 * 3 * 4, dtype=torch.float32).reshape(2, 3, 4)
    hidden = make_full_input(past, 5, "hidden")
    assert hidden.shape == (2, 8, 4) and torch.equal(hidden[:, :3], past) and not hidden[:, 3:].any()
    rep = make_full_input(past, 5, "repeated")
    assert torch.equal(rep[:, 3:], past[:, -1:].expand(2, 5, 4))
    assert make_full_input(past, 0, "hidden").shape == past.shape
    with pytest.raises(ValueError):
        make_full_input(past, 2, "mirror")


@pytest.mark.parametrize("mode", ["none", "even", "odd", "window-2", "window-3"])
def test_subsampling_modes(tmp_path, mode):
    path = _index_store(tmp_path / "s.h5", lengths=(200, 60, 9))
    with pytest.warns(UserWarning, match="shorter"):
        ds = WindowDataset(path, past_frames=6, future_frames=4, subsample=mode, normalise=False)
    assert ds.span == window_span(10, mode)
    batch = WindowBatchSampler(ds, 512, seed=1).batch(0)
    idx = torch.cat([batch["past"], batch["future"]], 1)[..., 10]  # (B, 10) frame indices
    start = batch["start"][:, None].float()
    steps = idx[:, 1:] - idx[:, :-1]
    if mode == "none":
        assert torch.all(steps == 1)
    elif mode in ("even", "odd"):
        assert torch.all(steps == 2) and torch.all(idx % 2 == (0 if mode == "even" else 1))
    else:
        n = int(mode.split("-")[1])
        rel = idx - start
        k = torch.arange(10).float()
        assert torch.all((rel >= n * k) & (rel < n * (k + 1)))  # one frame per block of n
        assert len(torch.unique(rel[:, 0])) == n  # the choice inside the block varies
    lengths = torch.tensor([200.0, 60.0, 9.0])
    seq = batch["sequence"]
    assert torch.all(idx.max(1).values < lengths[seq])
    assert torch.all(batch["past"][..., 11] == seq[:, None].float())
    assert torch.all(batch["betas"][:, 0] == seq.float()) and batch["betas"].shape == (512, 10)
    assert ds.names == ["seq0", "seq1"]  # seq2 (9 frames) is shorter than any window


def test_determinism_normalisation_zero_root_and_weighting(tmp_path):
    path = _index_store(tmp_path / "s.h5", lengths=(400, 40, 30))
    ds = WindowDataset(path, past_frames=10, future_frames=5, zero_root=True, seed=7)
    s = WindowBatchSampler(ds, 64)
    torch.testing.assert_close(s.batch(3)["past"], s.batch(3)["past"])
    assert not torch.equal(s.batch(3)["start"], s.batch(4)["start"])
    torch.testing.assert_close(ds[5]["past"], ds[5]["past"])
    raw = ds.denormalise(s.batch(0)["past"])
    assert torch.allclose(raw[..., :3], torch.zeros(()), atol=1e-5)  # root orientation zeroed
    assert torch.allclose(raw[..., 12], torch.tensor(0.1), atol=1e-5)
    # windows weighting draws the long sequence in proportion to its windows
    big = WindowBatchSampler(ds, 20000, seed=0).batch(0)["sequence"].float()
    share = (big == 0).float().mean().item()
    assert abs(share - 386 / (386 + 26 + 16)) < 0.02
    seq_ds = WindowDataset(path, past_frames=10, future_frames=5, weighting="sequence")
    share = (WindowBatchSampler(seq_ds, 20000, seed=0).batch(0)["sequence"] == 0).float().mean().item()
    assert abs(share - 1 / 3) < 0.02
    # deterministic enumeration of every window with a stride, usable with a DataLoader
    eval_ds = WindowDataset(path, past_frames=10, future_frames=5, random_crop=False, stride=5, normalise=False)
    assert len(eval_ds) == sum((t - 15 + 1 + 4) // 5 for t in (400, 40, 30))
    loader = torch.utils.data.DataLoader(eval_ds, batch_size=32)
    starts = torch.cat([b["start"] for b in loader])
    assert starts[:3].tolist() == [0, 5, 10] and len(starts) == len(eval_ds)
    assert eval_ds[0]["action"].item() == eval_ds.actions.index("act0")


def test_window_errors(tmp_path):
    path = _index_store(tmp_path / "s.h5", lengths=(12, 14), splits=("train", "test"))
    with pytest.raises(InputError, match="long enough"):
        with pytest.warns(UserWarning):
            WindowDataset(path, past_frames=50, future_frames=25)
    with pytest.raises(InputError, match="no split"):
        WindowDataset(path, split="val", past_frames=2, future_frames=2)
    with pytest.raises(ValueError):
        WindowDataset(path, past_frames=2, future_frames=2, subsample="window-x")


def test_representations_and_zero_translation(tmp_path):
    from shapecast.geometry.rotations import rotvec_to_rotmat

    rng = np.random.default_rng(3)
    f = torch.tensor(rng.normal(0, 0.5, (4, 117)))
    cmu = get_representation("cmu117")
    assert cmu.translation_dims == (0, 1, 2) and cmu.root_orientation_dims == (3, 4, 5) and cmu.num_joints == 38
    rot = cmu.features_to_local_rotmats(f)
    torch.testing.assert_close(rot, rotvec_to_rotmat(f[:, 3:].reshape(4, 38, 3)).transpose(-1, -2))  # row-vector file
    torch.testing.assert_close(cmu.root_position_m(f), f[:, :3] * 0.0254 / 0.45)
    smpl = get_representation("smpl72")
    g = torch.tensor(rng.normal(0, 0.5, (4, 72)))
    torch.testing.assert_close(smpl.features_to_local_rotmats(g), rotvec_to_rotmat(g.reshape(4, 24, 3)))
    assert smpl.translation_dims == () and smpl.root_position_m(g).abs().sum() == 0
    path = tmp_path / "c.h5"
    with StoreWriter(path, kind="cmu", representation="cmu117", fps=25) as w:
        w.add("a", rng.normal(5, 1, (40, 117)), split="train")
        w.finish()
    ds = WindowDataset(path, past_frames=5, future_frames=5, zero_root=True, zero_translation=True)
    raw = ds.denormalise(ds[0]["past"])
    assert torch.allclose(raw[:, :6], torch.zeros(()), atol=1e-5) and (raw[:, 6:].abs() > 0).all()
    assert "betas" not in ds[0]
