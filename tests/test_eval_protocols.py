"""Protocol window draws equal the published recipe; horizons; skipping of incomplete actions."""

import numpy as np
import pytest

from shapecast.evaluation.protocols import PROTOCOLS, SequenceRef, get_protocol, horizon_frames, srnn_draws


def _recipe(t1, t2, rounds):
    # The published protocols (Martinez et al. 2017, Mao et al. 2019), written out literally.
    rng = np.random.RandomState(1234567890)
    out = []
    for _ in range(rounds):
        out.append((1, rng.randint(16, t1 - 150)))
        out.append((2, rng.randint(16, t2 - 150)))
    return out


def _h36m_like(action, t1, t2, subject="S5"):
    return [
        SequenceRef(f"{subject}/{action}_1", action, t1, subject, "1"),
        SequenceRef(f"{subject}/{action}_2", action, t2, subject, "2"),
    ]


def test_srnn_draws_equal_recipe():
    assert srnn_draws(1612, 1290, 4) == _recipe(1612, 1290, 4)
    assert srnn_draws(700, 2500, 128) == _recipe(700, 2500, 128)


def test_martinez8_windows_alternate_subactions_and_start_at_the_draw():
    seqs = _h36m_like("walking", 1612, 1290) + _h36m_like("eating", 1180, 1300)
    wins = PROTOCOLS["martinez8"].windows(seqs)
    assert list(wins) == ["eating", "walking"]
    for action, (t1, t2) in {"walking": (1612, 1290), "eating": (1180, 1300)}.items():
        w = wins[action]
        assert len(w) == 8
        assert [x.sequence for x in w] == [f"S5/{action}_{s}" for s in (1, 2) * 4]
        assert [x.start for x in w] == [i for _, i in _recipe(t1, t2, 4)]  # observed i..i+49, predicted i+50..i+74


def test_mao256_windows_are_128_rounds_of_the_same_draws():
    seqs = _h36m_like("phoning", 1000, 900)
    w = PROTOCOLS["mao256"].windows(seqs)["phoning"]
    assert len(w) == 256
    assert [x.start for x in w] == [i for _, i in _recipe(1000, 900, 128)]
    # the first 8 equal martinez8's (same generator, same order)
    assert w[:8] == PROTOCOLS["martinez8"].windows(seqs)["phoning"]


def test_horizon_frame_indices():
    m8 = PROTOCOLS["martinez8"].horizon_indices(25)
    assert m8 == {80: 1, 160: 3, 320: 7, 400: 9, 560: 13, 1000: 24}
    mao = PROTOCOLS["mao256"].horizon_indices(25)
    assert [i + 1 for i in mao.values()] == [2, 4, 8, 10, 14, 18, 22, 25]
    assert PROTOCOLS["thesis1000"].horizon_indices(25)[2000] == 49
    assert horizon_frames(100, 50) == 5
    with pytest.raises(ValueError):
        horizon_frames(90, 25)  # 2.25 frames
    with pytest.raises(ValueError):
        PROTOCOLS["martinez8"].horizon_indices(50)  # 1000 ms = 50 frames > 25 predicted


def test_missing_subaction_skips_action_with_warning():
    seqs = _h36m_like("walking", 1612, 1290) + [SequenceRef("S5/smoking_1", "smoking", 1500, "S5", "1")]
    with pytest.warns(UserWarning, match="skipping 'smoking'.*sub-action 2"):
        wins = PROTOCOLS["martinez8"].windows(seqs)
    assert list(wins) == ["walking"]


def test_too_short_sequence_skips_action_with_warning():
    seqs = _h36m_like("posing", 160, 1290)
    with pytest.warns(UserWarning, match="shorter than 167"):
        assert PROTOCOLS["mao256"].windows(seqs) == {}


def test_thesis1000_is_seeded_uniform_and_valid():
    seqs = [
        SequenceRef("a", "walk", 300, "s1"),
        SequenceRef("b", "walk", 120, "s2"),
        SequenceRef("c", "walk", 60, "s3"),
    ]
    p = PROTOCOLS["thesis1000"]
    w1, w2 = p.windows(seqs)["walk"], p.windows(list(reversed(seqs)))["walk"]
    assert w1 == w2 and len(w1) == 1000
    lengths = {s.name: s.num_frames for s in seqs}
    assert all(0 <= x.start and x.start + 100 <= lengths[x.sequence] for x in w1)
    share_b = sum(x.sequence == "b" for x in w1) / 1000  # b has 21 of the 222 windows
    assert abs(share_b - 21 / 222) < 0.03
    assert not any(x.sequence == "c" for x in w1)


def test_all_protocol_stride():
    seqs = [SequenceRef("a", "x", 100), SequenceRef("b", "x", 80)]
    w = get_protocol("all", stride=10).windows(seqs)["x"]
    assert [(x.sequence, x.start) for x in w] == [("a", 0), ("a", 10), ("a", 20), ("b", 0)]
    assert get_protocol("all:25").stride == 25
    with pytest.raises(ValueError):
        get_protocol("martinez8", stride=3)
    with pytest.raises(ValueError):
        get_protocol("nope")
