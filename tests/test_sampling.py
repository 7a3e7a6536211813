import numpy as np
import trimesh

from assembly_sim.geometry import sampling
from tests.common import assert_close


def test_surface_samples_lie_on_surface_and_are_uniform():
    box = trimesh.creation.box((1.0, 2.0, 3.0))
    pts = sampling.sample_surface(box.vertices, box.faces, 20000, np.random.default_rng(0))
    # Every sample is on a face of the box: one coordinate at its half extent.
    on_face = np.isclose(np.abs(pts), [0.5, 1.0, 1.5], atol=1e-9).any(axis=1)
    assert on_face.all()
    # Area weighting: the two 2x3 faces (x = +-0.5) carry 12/22 of the area.
    frac = np.isclose(np.abs(pts[:, 0]), 0.5).mean()
    assert abs(frac - 12 / 22) < 0.01


def test_fps_spreads_points():
    rng = np.random.default_rng(0)
    dense = rng.random((5000, 3))
    idx = sampling.farthest_point_sampling(dense, 200)
    assert len(np.unique(idx)) == 200
    chosen = dense[idx]
    d = np.linalg.norm(chosen[:, None] - chosen[None], axis=-1) + np.eye(200) * 9
    rand = dense[rng.choice(5000, 200, replace=False)]
    dr = np.linalg.norm(rand[:, None] - rand[None], axis=-1) + np.eye(200) * 9
    assert d.min(axis=1).mean() > 1.3 * dr.min(axis=1).mean()


def test_surface_moments_exact_for_box():
    box = trimesh.creation.box((1.0, 2.0, 4.0))
    box.apply_translation((1, 2, 3))
    c, cov = sampling.surface_moments(box.vertices, box.faces)
    assert_close(c, [1, 2, 3], atol=1e-12)
    pts = sampling.sample_surface(box.vertices, box.faces, 200000, np.random.default_rng(1))
    assert_close(cov, np.cov(pts.T), atol=5e-3)


def test_pca_frame_orders_axes_by_variance_and_is_right_handed():
    box = trimesh.creation.box((0.2, 3.0, 1.0))
    rot = trimesh.transformations.random_rotation_matrix(np.random.default_rng(2).random(3))
    box.apply_transform(rot)
    pts = sampling.sample_surface(box.vertices, box.faces, 5000, np.random.default_rng(0))
    centre, frame = sampling.pca_frame(box.vertices, box.faces, pts)
    canon = (box.vertices - centre) @ frame
    ext = canon.max(0) - canon.min(0)
    assert_close(ext, [3.0, 1.0, 0.2], atol=1e-9)
    assert np.linalg.det(frame) > 0


def test_normalisation_transform():
    v = np.random.default_rng(0).random((50, 3)) * [3, 1, 2] + 5
    s, o = sampling.normalisation_transform(v)
    w = v * s + o
    assert abs(np.linalg.norm(np.ptp(w, axis=0)) - 1) < 1e-12
    assert abs(w[:, 2].min()) < 1e-12
    assert_close((w.max(0) + w.min(0))[:2], [0, 0], atol=1e-12)


def test_equivalence_groups():
    groups = sampling.equivalence_groups(np.array([0.5, 0.2, 0.5004, 0.9, 0.2]), tolerance=1e-3)
    assert groups == [[0, 2], [1, 4], [3]]


def test_ground_truth_order_bottom_to_top_then_far_first():
    centres = np.array([[0, 0, 0.8], [1, 1, 0.1], [-1, -1, 0.1], [0, 0, 0.5]])
    groups = [[0], [1, 2], [3]]
    eye = np.array([-3.0, -3.0, 1.0])
    assert sampling.ground_truth_order(centres, groups, eye) == [1, 2, 3, 0]
