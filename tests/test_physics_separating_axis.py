import numpy as np
import pytest
import trimesh
from scipy.spatial import ConvexHull

from assembly_sim import pose as P
from assembly_sim.physics.separating_axis import hull_axes, penetration_depth


def _minkowski_depth(va: np.ndarray, vb: np.ndarray) -> float:
    """Reference depth: distance from the origin to the boundary of conv(va - vb), by qhull."""
    hull = ConvexHull((va[:, None, :] - vb[None, :, :]).reshape(-1, 3))
    offsets = hull.equations[:, 3] / np.linalg.norm(hull.equations[:, :3], axis=1)
    return max(0.0, float(-offsets.max()))


def _random_hull(rng: np.random.Generator, kind: int) -> np.ndarray:
    if kind == 0:
        v = trimesh.creation.box(rng.uniform(0.05, 0.4, 3)).vertices
    elif kind == 1:
        v = trimesh.creation.cylinder(rng.uniform(0.02, 0.2), rng.uniform(0.05, 0.5),
                                      sections=int(rng.integers(5, 33))).vertices
    else:
        v = rng.normal(0, 0.1, (int(rng.integers(5, 50)), 3)) * rng.uniform(0.3, 1.5, 3)
    return np.asarray(v)[ConvexHull(v).vertices]


def test_box_axes():
    axes = hull_axes(trimesh.creation.box((0.1, 0.2, 0.3)).vertices)
    assert len(axes.face_normals) == 6  # 12 triangles, 6 planes
    assert axes.edge_normals.shape == (12, 2, 3)  # the face diagonals are no edges
    assert np.allclose(np.sort(np.abs(axes.edge_dirs), axis=1), [0, 0, 1])  # each along a box axis
    v = trimesh.creation.box((0.1, 0.2, 0.3)).vertices
    lengths = np.linalg.norm(v[axes.edges[:, 0]] - v[axes.edges[:, 1]], axis=1)
    assert sorted(np.round(lengths, 9)) == [0.1] * 4 + [0.2] * 4 + [0.3] * 4


def test_depth_matches_minkowski_difference():
    # Boxes, prisms (cylinder hulls) and random point clouds, randomly turned and overlapping.
    rng = np.random.default_rng(3)
    overlapping = 0
    for trial in range(300):
        ka, kb = rng.integers(0, 3, 2)
        ca, cb = _random_hull(rng, ka), _random_hull(rng, kb)
        ra, rb = P.quat_to_matrix(P.random_quat(rng)), P.quat_to_matrix(P.random_quat(rng))
        va, vb = ca @ ra.T, cb @ rb.T + rng.normal(0, 0.12, 3)
        got = penetration_depth(va, hull_axes(ca).turned(ra), vb, hull_axes(cb).turned(rb))
        truth = _minkowski_depth(va, vb)
        overlapping += truth > 0
        assert got == pytest.approx(truth, abs=1e-12), (trial, ka, kb)
    assert overlapping > 100


def test_aligned_boxes_edge_on_edge():
    # Parallel edges everywhere (the degenerate case of the edge-pair pruning).
    a = trimesh.creation.box((0.2, 0.2, 0.2)).vertices
    axes = hull_axes(a)
    for shift, depth in (((0.19, 0.19, 0.0), 0.01), ((0.2, 0.0, 0.0), 0.0), ((0.1, 0.05, 0.15), 0.05),
                         ((0.21, 0.0, 0.0), 0.0)):
        assert penetration_depth(a, axes, a + shift, axes) == pytest.approx(depth, abs=1e-15)
    # Turned 45 degrees about x and about y: a top edge along x under a bottom edge along y.
    r = P.quat_to_matrix(P.axis_angle_to_quat(np.array([np.pi / 4, 0, 0])))
    s = P.quat_to_matrix(P.axis_angle_to_quat(np.array([0, np.pi / 4, 0])))
    half_diag = 0.1 * np.sqrt(2)
    vb = a @ s.T + (0.0, 0.0, 2 * half_diag - 0.01)
    va = a @ r.T
    got = penetration_depth(va, axes.turned(r), vb, axes.turned(s))
    assert got == pytest.approx(_minkowski_depth(va, vb), abs=1e-12)
    assert got == pytest.approx(0.01, abs=1e-12)
