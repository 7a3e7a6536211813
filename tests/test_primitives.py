"""Mesh primitives: closed, outward-wound, the right size and volume; bad rings are rejected."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from assembly_sim.geometry import primitives as prim
from assembly_sim.geometry import solids
from tests.common import assert_close


def _tm(m: prim.Mesh) -> trimesh.Trimesh:
    return trimesh.Trimesh(m.vertices, m.faces, process=False)


def _polygon_area(ring: np.ndarray) -> float:
    x, y = ring[:, 0], ring[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


SOLIDS = {
    "box": lambda: prim.box((0.3, 0.2, 0.1), center=(1.0, -2.0, 0.5)),
    "sheared_box": lambda: prim.sheared_box((0.4, 0.03, 0.5), (0.0, 0.08)),
    "tapered": lambda: prim.tapered_box((0.05, 0.04), 0.7, 0.6),
    "tapered_straight": lambda: prim.tapered_box((0.05, 0.05), 0.7, 0.6, straight=0.1),
    "cylinder": lambda: prim.cylinder(0.2, 0.5, 24),
    "sheared_cylinder": lambda: prim.cylinder(0.01, 0.4, 12, shift=(0.0, 0.05)),
    "cone_frustum": lambda: prim.cone_frustum(0.01, 0.03, 0.4, 16),
    "rounded_slab": lambda: prim.rounded_slab((1.2, 0.7, 0.03), 0.1, 6),
    "hub": lambda: prim.prism(prim.regular_polygon(10, apothem=0.05), 0.0, 0.08),
}


@pytest.mark.parametrize("name", sorted(SOLIDS))
def test_solids_are_closed_and_outward(name):
    m = SOLIDS[name]()
    t = _tm(m)
    assert t.is_watertight and t.is_winding_consistent
    assert t.volume > 0, "faces must wind outwards (positive signed volume)"
    assert m.vertices.dtype == np.float64 and m.faces.dtype == np.int64
    assert len(m.faces) <= 500


def test_box_size_volume_and_bounds():
    m = prim.box((0.3, 0.2, 0.1), center=(1.0, -2.0, 0.5))
    assert len(m.vertices) == 8 and len(m.faces) == 12
    assert_close(m.bounds, [[0.85, -2.1, 0.45], [1.15, -1.9, 0.55]], atol=1e-12)
    assert _tm(m).volume == pytest.approx(0.3 * 0.2 * 0.1, rel=1e-12)


def test_prism_volume_is_area_times_height():
    for ring in (
        prim.circle(0.2, 24),
        prim.rounded_rectangle(1.0, 0.6, 0.1, 5),
        prim.regular_polygon(7, radius=0.3),
    ):
        m = prim.prism(ring, -0.1, 0.4)
        assert _tm(m).volume == pytest.approx(_polygon_area(ring) * 0.5, rel=1e-10)


def test_shear_keeps_volume_and_moves_the_top():
    m = prim.sheared_box((0.4, 0.03, 0.5), (0.0, 0.08), center=(0.0, 0.1, 1.0))
    assert _tm(m).volume == pytest.approx(0.4 * 0.03 * 0.5, rel=1e-12)
    top = m.vertices[m.vertices[:, 2] > 1.0]
    bottom = m.vertices[m.vertices[:, 2] < 1.0]
    assert_close(top[:, 1].mean() - bottom[:, 1].mean(), 0.08, atol=1e-12)
    assert_close((top[:, 1].mean() + bottom[:, 1].mean()) / 2, 0.1, atol=1e-12)
    # Caps stay horizontal: every vertex is on one of the two cap planes.
    assert set(np.round(m.vertices[:, 2], 12)) == {0.75, 1.25}


def test_cone_frustum_volume_approaches_the_analytic_one():
    m = prim.cone_frustum(0.01, 0.03, 0.4, 64)
    exact = np.pi * 0.4 / 3 * (0.01**2 + 0.01 * 0.03 + 0.03**2)
    assert _tm(m).volume == pytest.approx(exact, rel=0.01)
    assert_close(m.bounds[:, 2], [-0.2, 0.2], atol=1e-12)


def test_tapered_leg_keeps_its_top_straight():
    m = prim.tapered_box((0.05, 0.04), 0.7, 0.5, straight=0.1)
    z = m.vertices[:, 2]
    assert sorted(set(np.round(z, 12))) == [-0.35, 0.25, 0.35]
    for level in (0.25, 0.35):
        ring = m.vertices[np.isclose(z, level)]
        assert_close(np.ptp(ring[:, :2], axis=0), [0.05, 0.04], atol=1e-12)
    assert_close(np.ptp(m.vertices[np.isclose(z, -0.35)][:, :2], axis=0), [0.025, 0.02], atol=1e-12)


def test_regular_polygon_apothem_and_facet_direction():
    ring = prim.regular_polygon(10, apothem=0.05, normal_angle=-np.pi / 2)
    mids = 0.5 * (ring + np.roll(ring, -1, axis=0))
    assert_close(np.linalg.norm(mids, axis=1), np.full(10, 0.05), atol=1e-12)
    assert_close(mids[0] / 0.05, [0.0, -1.0], atol=1e-12)
    with pytest.raises(ValueError):
        prim.regular_polygon(6)
    with pytest.raises(ValueError):
        prim.regular_polygon(2, radius=1.0)


def test_rounded_rectangle_is_inside_its_box_and_touches_the_sides():
    ring = prim.rounded_rectangle(1.0, 0.6, 0.1, 6, center=(0.2, 0.0))
    assert ring.shape == (28, 2)
    assert_close(ring.min(axis=0), [-0.3, -0.3], atol=1e-12)
    assert_close(ring.max(axis=0), [0.7, 0.3], atol=1e-12)
    # Rectangle minus the four corner squares plus four fans of 6 chord triangles each.
    expected = 0.6 - 4 * 0.1**2 + 4 * 6 * 0.5 * 0.1**2 * np.sin(np.pi / 12)
    assert _polygon_area(ring) == pytest.approx(expected, rel=1e-12)
    with pytest.raises(ValueError):
        prim.rounded_rectangle(1.0, 0.6, 0.3)


@pytest.mark.parametrize(
    "sections",
    [
        [(0.0, prim.rectangle(1, 1))],
        [(0.0, prim.rectangle(1, 1)), (0.0, prim.rectangle(1, 1))],
        [(0.0, prim.rectangle(1, 1)[::-1]), (1.0, prim.rectangle(1, 1)[::-1])],
        [(0.0, prim.rectangle(1, 1)), (1.0, prim.circle(0.5, 8))],
        [
            (0.0, np.array([[0, 0], [1, 0], [0.2, 0.2], [0, 1.0]])),
            (1.0, np.array([[0, 0], [1, 0], [0.2, 0.2], [0, 1.0]])),
        ],
    ],
    ids=["one_ring", "flat", "clockwise", "ring_sizes", "concave"],
)
def test_loft_rejects_bad_sections(sections):
    with pytest.raises(ValueError):
        prim.loft(sections)


def test_bad_sizes_are_rejected():
    with pytest.raises(ValueError):
        prim.box((0.1, 0.0, 0.1))
    with pytest.raises(ValueError):
        prim.cylinder(0.1, -1.0)
    with pytest.raises(ValueError):
        prim.tapered_box((0.1, 0.1), 0.5, 0.5, straight=0.5)


@pytest.mark.parametrize("axis", ["x", "y", "z"])
def test_rotation_to_axis_lays_z_onto_the_axis(axis):
    r = prim.rotation_to_axis(axis)
    assert_close(r @ r.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0)
    assert_close(r @ [0, 0, 1], np.eye(3)["xyz".index(axis)], atol=1e-12)
    rail = prim.cylinder(0.02, 1.0, 16)
    laid = rail.transformed(r, (0.0, 0.0, 2.0))
    extent = np.ptp(laid.vertices, axis=0)
    assert extent["xyz".index(axis)] == pytest.approx(1.0)
    assert _tm(laid).volume == pytest.approx(_tm(rail).volume)


def test_transformed_moves_rigidly_and_shares_faces():
    m = prim.box((0.3, 0.2, 0.1))
    r = prim.rotation_z(0.7)
    moved = m.transformed(r, (1.0, 2.0, 3.0))
    assert moved.faces is m.faces
    assert_close(moved.vertices, m.vertices @ r.T + [1.0, 2.0, 3.0], atol=1e-12)
    d0 = np.linalg.norm(m.vertices[:, None] - m.vertices[None], axis=-1)
    d1 = np.linalg.norm(moved.vertices[:, None] - moved.vertices[None], axis=-1)
    assert_close(d0, d1, atol=1e-12)
    assert _tm(moved).volume == pytest.approx(_tm(m).volume)


# --------------------------------------------------------------------------- concave solids


def _closed(m: prim.Mesh) -> trimesh.Trimesh:
    t = _tm(m)
    assert t.is_watertight and t.is_winding_consistent and t.volume > 0
    assert m.vertices.dtype == np.float64 and m.faces.dtype == np.int64
    return t


def test_extrude_with_holes_is_closed_and_has_the_right_volume():
    outer = solids.rectangle_ring(-0.2, 0.0, 0.2, 0.5)
    holes = [solids.rectangle_ring(-0.15, 0.05, 0.15, 0.2), prim.circle(0.05, 16, center=(0.0, 0.35))]
    area = 0.4 * 0.5 - 0.3 * 0.15 - abs(solids.signed_area(holes[1]))
    for rings in (holes, [h[::-1] for h in holes]):  # orientation does not matter
        t = _closed(solids.extrude(outer[::-1], rings, -0.01, 0.02))
        assert t.volume == pytest.approx(area * 0.03, rel=1e-12)
    # A concave outline (an L) without holes.
    ell = np.array([[0, 0], [1, 0], [1, 0.2], [0.2, 0.2], [0.2, 1], [0, 1.0]])
    assert _closed(solids.extrude(ell, (), 0, 0.1)).volume == pytest.approx(0.36 * 0.1, rel=1e-12)


@pytest.mark.parametrize("plane,axis", [("xy", 2), ("xz", 1), ("yz", 0)])
def test_profile_is_drawn_in_its_plane(plane, axis):
    m = solids.profile(solids.rectangle_ring(0.0, 0.0, 0.3, 0.5), 0.04, plane, offset=0.7)
    _closed(m)
    lo, hi = m.bounds
    assert_close(0.5 * (lo[axis] + hi[axis]), 0.7, atol=1e-12)
    assert hi[axis] - lo[axis] == pytest.approx(0.04)
    in_plane = [k for k in range(3) if k != axis]
    assert_close(hi[in_plane] - lo[in_plane], [0.3, 0.5], atol=1e-12)
    assert_close(lo[in_plane], [0.0, 0.0], atol=1e-12)


def test_sweep_of_a_straight_path_is_a_box_and_bends_keep_the_width():
    straight = solids.sweep(np.array([[0.0, 0.0], [0.0, 0.6]]), prim.rectangle(0.04, 0.03), "yz")
    t = _closed(straight)
    assert t.volume == pytest.approx(0.04 * 0.03 * 0.6, rel=1e-12)
    path = solids.fillet(np.array([[-0.2, 0.0], [-0.2, 0.4], [0.2, 0.4], [0.2, 0.0]]), 0.06, 6)
    u = solids.sweep(path, prim.rectangle(0.03, 0.02), "yz")
    t = _closed(u)
    # The centre line's length times the section (Pappus holds for the mitred bends within 1 %).
    length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
    assert t.volume == pytest.approx(length * 0.03 * 0.02, rel=0.01)
    lo, hi = u.bounds
    assert_close([lo[1], hi[1], hi[2], lo[2]], [-0.215, 0.215, 0.415, 0.0], atol=1e-12)
    # The straight stretches keep flat faces: the legs' outer faces lie on y = +-0.215.
    assert np.sum(np.isclose(u.vertices[:, 1], -0.215)) >= 4
    with pytest.raises(ValueError, match="sharply"):
        solids.sweep(np.array([[0.0, 0.0], [0.0, 1.0], [0.01, 0.0]]), prim.rectangle(0.03, 0.02), "yz")


def test_fillet_rounds_corners_with_the_given_radius():
    pts = solids.fillet(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]), 0.2, 8)
    arc = pts[1:-1]
    assert_close(np.linalg.norm(arc - [0.8, 0.2], axis=1), np.full(len(arc), 0.2), atol=1e-12)
    assert_close(arc[0], [0.8, 0.0], atol=1e-12)
    assert_close(arc[-1], [1.0, 0.2], atol=1e-12)


def test_booleans_and_open_box():
    a, b = prim.box((0.4, 0.4, 0.4)), prim.box((0.2, 0.2, 0.6))
    assert _closed(solids.union(a, b)).volume == pytest.approx(0.4**3 + 0.2 * 0.2 * 0.2, rel=1e-9)
    assert _closed(solids.difference(a, b)).volume == pytest.approx(0.4**3 - 0.2 * 0.2 * 0.4, rel=1e-9)
    box = solids.open_box((0.4, 0.3, 0.15), 0.01, 0.02)
    t = _closed(box)
    assert t.volume == pytest.approx(0.4 * 0.3 * 0.15 - 0.38 * 0.28 * 0.13, rel=1e-9)
    assert_close(box.bounds, [[-0.2, -0.15, -0.075], [0.2, 0.15, 0.075]], atol=1e-12)
    assert solids.convexity(box) < 0.5 and solids.convexity(a) == pytest.approx(1.0)
    with pytest.raises(ValueError):
        solids.open_box((0.1, 0.1, 0.1), 0.06)
    with pytest.raises(ValueError):
        solids.difference(a, prim.box((1.0, 1.0, 1.0)))


def test_bad_polygons_are_rejected():
    with pytest.raises(ValueError):
        solids.extrude(np.array([[0.0, 0.0], [1.0, 0.0]]))
    with pytest.raises(ValueError):
        solids.extrude(np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]))
    with pytest.raises(ValueError):
        solids.extrude(solids.rectangle_ring(0, 0, 1, 1), z0=1.0, z1=1.0)
    with pytest.raises(ValueError):
        solids.profile(solids.rectangle_ring(0, 0, 1, 1), 0.1, "zz")
