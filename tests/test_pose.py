import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from assembly_sim import pose as P
from tests.common import assert_close


@pytest.fixture
def rng():
    return np.random.default_rng(0)


def test_quat_matrix_round_trip_matches_scipy(rng):
    q = P.random_quat(rng, 200)
    m = P.quat_to_matrix(q)
    assert_close(m, Rotation.from_quat(P.wxyz_to_xyzw(q)).as_matrix(), atol=1e-12)
    assert_close(P.matrix_to_quat(m), q, atol=1e-9)


def test_multiply_composes_rotations(rng):
    a, b = P.random_quat(rng, 50), P.random_quat(rng, 50)
    assert_close(
        P.quat_to_matrix(P.quat_multiply(a, b)), P.quat_to_matrix(a) @ P.quat_to_matrix(b), atol=1e-12
    )


def test_axis_angle_round_trip(rng):
    v = rng.normal(size=(100, 3))
    v *= (rng.random((100, 1)) * np.pi) / np.linalg.norm(v, axis=1, keepdims=True)
    assert_close(P.quat_to_axis_angle(P.axis_angle_to_quat(v)), v, atol=1e-9)
    assert_close(P.axis_angle_to_quat(np.zeros(3)), [1, 0, 0, 0])


def test_interpolate_goes_the_shorter_way_in_proportion(rng):
    a = np.concatenate([rng.normal(size=3), P.random_quat(rng)])
    b = np.concatenate([rng.normal(size=3), -P.random_quat(rng)])
    whole = float(P.rotation_angle(a[3:], b[3:]))
    for f in (0.0, 0.25, 0.5, 1.0):
        m = P.interpolate(a, b, f)
        assert_close(m[:3], a[:3] + f * (b[:3] - a[:3]), atol=1e-12)
        assert float(P.rotation_angle(m[3:], a[3:])) == pytest.approx(f * whole, abs=1e-9)
        assert float(P.rotation_angle(m[3:], b[3:])) == pytest.approx((1 - f) * whole, abs=1e-9)


def test_apply_compose_inverse(rng):
    a = np.concatenate([rng.normal(size=(10, 3)), P.random_quat(rng, 10)], axis=1)
    b = np.concatenate([rng.normal(size=(10, 3)), P.random_quat(rng, 10)], axis=1)
    pts = rng.normal(size=(10, 7, 3))
    assert_close(P.apply_pose(P.compose(a, b), pts), P.apply_pose(a, P.apply_pose(b, pts)), atol=1e-12)
    assert_close(P.apply_pose(P.inverse(a), P.apply_pose(a, pts)), pts, atol=1e-12)
    assert_close(
        P.matrix_to_pose(P.pose_to_matrix(a)), np.concatenate([a[:, :3], P.normalize_quat(a[:, 3:])], 1)
    )


def test_scalar_order_conversion_only_moves_w():
    q = np.array([0.1, 0.2, 0.3, 0.4])
    assert_close(P.wxyz_to_xyzw(q), [0.2, 0.3, 0.4, 0.1])
    assert_close(P.xyzw_to_wxyz(P.wxyz_to_xyzw(q)), q)


def test_random_quat_is_uniform(rng):
    # The mean of a uniformly random rotation matrix is zero.
    m = P.quat_to_matrix(P.random_quat(rng, 20000)).mean(axis=0)
    assert np.abs(m).max() < 0.03


def test_rotation_angle():
    q = P.axis_angle_to_quat(np.array([0.0, 0.0, 0.5]))
    assert P.rotation_angle(q, -q) == pytest.approx(0.0, abs=1e-7)
    assert P.rotation_angle(q, P.IDENTITY_POSE[3:]) == pytest.approx(0.5)


def test_validate_poses():
    good = np.tile(P.IDENTITY_POSE, (3, 1))
    assert P.validate_poses(good, 3) is None
    assert "expected 4" in P.validate_poses(good, 4)
    bad = good.copy()
    bad[1, 0] = np.nan
    assert "NaN" in P.validate_poses(bad)
    bad = good.copy()
    bad[2, 3] = 2.0
    assert "not unit" in P.validate_poses(bad)
    assert "shape" in P.validate_poses(good[:, :6])


def test_the_cube_rotations_are_the_24_proper_ones_identity_first():
    assert P.CUBE_ROTATIONS.shape == (24, 3, 3)
    assert np.array_equal(P.CUBE_ROTATIONS[0], np.eye(3))
    assert np.allclose(np.linalg.det(P.CUBE_ROTATIONS), 1.0)
    assert len({m.tobytes() for m in P.CUBE_ROTATIONS}) == 24
    assert np.allclose(np.abs(P.CUBE_ROTATIONS).sum(axis=1), 1.0)  # signed permutations
