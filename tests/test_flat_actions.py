import numpy as np
import pytest
from gymnasium import spaces

from policies.flat_actions import FlatHybridActions

SPACE = spaces.Dict({"primitive": spaces.Discrete(15), "refine": spaces.Box(-1.0, 1.0, (9,), np.float32)})


def test_flat_space_bounds_and_decoding_round_and_clip():
    flat = FlatHybridActions(SPACE)
    assert flat.space.shape == (10,) and flat.space.low[0] == 0 and flat.space.high[0] == 14
    assert np.all(flat.space.low[1:] == -1) and np.all(flat.space.high[1:] == 1)
    row = np.array([2.6] + [0.5, -3.0, 7.0] + [0.0] * 6)
    out = flat.decode(row, "uav_0")
    assert out["primitive"] == 3 and out["refine"].dtype == np.float32
    assert out["refine"][:3].tolist() == [0.5, -1.0, 1.0]
    assert flat.decode(np.r_[-4.0, np.zeros(9)], "a")["primitive"] == 0
    assert flat.decode(np.r_[99.0, np.zeros(9)], "a")["primitive"] == 14
    assert SPACE.contains(flat.decode(np.r_[7.4, np.full(9, 5.0)], "a"))


def test_bad_flat_actions_are_refused_by_name():
    flat = FlatHybridActions(SPACE)
    with pytest.raises(ValueError, match="uav_3 contains NaN"):
        flat.decode(np.r_[1.0, np.nan, np.zeros(8)], "uav_3")
    with pytest.raises(ValueError, match="shape"):
        flat.decode(np.zeros(9), "uav_3")
    with pytest.raises(TypeError, match="Dict"):
        FlatHybridActions(spaces.Box(-1, 1, (10,)))
