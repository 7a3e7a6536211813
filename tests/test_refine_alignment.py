"""The squaring prior of refinement (assembly_sim/refine/alignment.py)."""

import numpy as np
import pytest

from assembly_sim import pose as P
from assembly_sim.pose import CUBE_ROTATIONS
from assembly_sim.refine.alignment import square_rotations
from assembly_sim.refine.config import RefineConfig


def test_a_rotation_near_a_square_one_is_squared_and_a_far_one_is_not():
    rng = np.random.default_rng(0)
    square = P.matrix_to_quat(CUBE_ROTATIONS[[3, 17, 0]])
    axes = rng.normal(size=(3, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    turns = P.axis_angle_to_quat(axes * np.radians([[10.0], [14.0], [30.0]]))
    quats = P.quat_multiply(turns, square)
    out, which = square_rotations(quats, 15.0)
    assert which.tolist() == [True, True, False]
    assert np.degrees(P.rotation_angle(out[:2], square[:2])).max() < 1e-6
    assert np.array_equal(out[2], quats[2])  # left as it was
    assert np.all(np.sum(out * quats, axis=1) > 0)  # the prediction's hemisphere
    none, which = square_rotations(quats, 0.0)
    assert not which.any() and np.array_equal(none, quats)


def test_the_setting_is_checked():
    with pytest.raises(ValueError, match="square_deg"):
        RefineConfig(square_deg=45)


def test_a_turn_that_moves_the_part_far_is_not_squared():
    quats = P.axis_angle_to_quat(np.radians([[0.0, 0.0, 10.0]] * 2))  # 10 degrees off the identity
    out, which = square_rotations(quats, 15.0, reach=np.array([0.1, 0.5]), max_move=0.06)
    # 2 sin(5 deg) x reach: 0.017 for a leg, 0.087 at a board's far edge
    assert which.tolist() == [True, False]
    assert np.allclose(out[0], [1.0, 0.0, 0.0, 0.0]) and np.array_equal(out[1], quats[1])
