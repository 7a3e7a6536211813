"""Interpenetration and contact of posed part surfaces, pair by pair.

For each pair of parts whose bounding boxes (grown by the contact distance) meet, the samples of
each surface (:mod:`~assembly_sim.physics.surface`) are tested against the other surface, in the
other part's canonical frame (one rigid transform of the samples, no mesh is moved):

- **Penetration depth**: the largest distance to the other surface of a sample that lies inside
  it (winding number ``|w| > 0.5``), both ways. Flush faces give ~0.
- **Overlap volume**: exact (manifold3d boolean intersection) when both meshes are closed;
  otherwise the inside-both fraction of a stratified point set in the overlap of the two boxes
  (generalised winding numbers), only computed when some sample is inside the other surface.
  As a fraction of the smaller part's volume.
- **Contact**: samples within ``contact_distance`` of the other surface. Those whose face is
  parallel to the other surface at the nearest point (within ``CONTACT_ANGLE_DEG``), plus those
  inside the other part (a dowel in its hole), make the **contact area** of the joint: an edge or
  a corner that grazes a face has next to none. A few points spread over the joint by
  farthest-point selection, each with its share of the area, are where the jointed stability
  check lets the joint pull.
- **Support**: every sample within the contact distance can be pushed on (compression, along
  the other surface's normal): an open tube's rim resting on a panel supports it, but holds it
  no more than a face would without a joint.
- **Ground**: samples within ``ground_distance`` of z = 0 rest on the floor.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from assembly_sim import pose as P
from assembly_sim.physics.surface import PartSurface

CONTACT_ANGLE_DEG = 20.0
# A sample this close to the other surface lies on it (flush faces): not inside, whatever the
# winding number says (it is 0.5 on the surface itself, so its sign there is noise).
FLUSH_DISTANCE = 1e-6
CONTACT_POINTS_PER_PATCH = 8  # per side of a contact, for support and for the joint
VOLUME_GRID = 20
_COS = float(np.cos(np.radians(CONTACT_ANGLE_DEG)))


@dataclass
class ContactPatch:
    """Contact of one part with another part or the floor, as forces on that part.

    Attributes:
        support_points: ``(K, 3)`` world points where the other body can push on this part.
        support_normals: ``(K, 3)`` unit direction of that push (the other surface's normal,
            facing this part; straight up for the floor).
        joint_points: ``(M, 3)`` world points of the face contact (the joint), empty for the
            floor and for a contact that only grazes.
        joint_areas: ``(M,)`` face-contact area each joint point stands for.
    """

    support_points: np.ndarray
    support_normals: np.ndarray
    joint_points: np.ndarray
    joint_areas: np.ndarray

    @property
    def area(self) -> float:
        """Face-contact area of the joint."""
        return float(self.joint_areas.sum())


@dataclass
class PairGeometry:
    """How two posed surfaces ``(i, j)``, ``i < j``, meet.

    Attributes:
        min_distance: smallest sample-to-surface distance (0 when they overlap).
        depth: penetration depth (0 when neither reaches into the other).
        overlap_fraction: intersection volume / the smaller part's volume.
        contact_area: face-contact area (the smaller of the two sides' measures).
        patch_i: the contact as forces on part ``i``, or None when apart.
    """

    min_distance: float
    depth: float = 0.0
    overlap_fraction: float = 0.0
    contact_area: float = 0.0
    patch_i: ContactPatch | None = None


@dataclass
class SurfaceQuery:
    """Result of :func:`surface_query`.

    Attributes:
        indices: the parts queried (sorted).
        pairs: per part pair within the contact distance, its :class:`PairGeometry`.
        ground: per part touching the floor, its floor contact patch.
        lowest_z: ``(N,)`` lowest world z of each queried part's surface (NaN for others).
    """

    indices: list[int]
    pairs: dict[tuple[int, int], PairGeometry] = field(default_factory=dict)
    ground: dict[int, ContactPatch] = field(default_factory=dict)
    lowest_z: np.ndarray | None = None


def _spread(points: np.ndarray, k: int) -> np.ndarray:
    """Indices of ``k`` points spread over ``points`` ``(n, 3)`` (farthest-point selection)."""
    n = len(points)
    if n <= k:
        return np.arange(n)
    chosen = [int(np.argmax(np.linalg.norm(points - points.mean(axis=0), axis=1)))]
    dist = np.linalg.norm(points - points[chosen[0]], axis=1)
    for _ in range(k - 1):
        nxt = int(np.argmax(dist))
        chosen.append(nxt)
        dist = np.minimum(dist, np.linalg.norm(points - points[nxt], axis=1))
    return np.array(chosen)


def _joint_points(points: np.ndarray, areas: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """``k`` points spread over a face contact, each carrying the area of the samples nearest to it."""
    pick = _spread(points, k)
    owner = np.argmin(np.linalg.norm(points[:, None] - points[pick][None], axis=2), axis=1)
    return points[pick].copy(), np.bincount(owner, weights=areas, minlength=len(pick))


@dataclass
class _Side:
    """The samples of part ``a`` near part ``b`` (inside ``b``'s box grown by the contact distance)."""

    world: np.ndarray  # (S, 3) world positions
    areas: np.ndarray  # (S,) area each stands for
    dist: np.ndarray  # (S,) distance to b's surface
    inside: np.ndarray  # (S,) bool: inside b
    parallel: np.ndarray  # (S,) bool: within the distance, its face parallel to b's surface there
    push: np.ndarray  # (S, 3) world direction in which b pushes a at the sample


def _side(
    sa: PartSurface, ra: np.ndarray, ta: np.ndarray,
    sb: PartSurface, rb: np.ndarray, tb: np.ndarray, grow: float,
) -> _Side:
    local = sa.points @ (rb.T @ ra).T + rb.T @ (ta - tb)  # a's samples in b's canonical frame
    near = np.flatnonzero(np.all((local >= sb.lo - grow) & (local <= sb.hi + grow), axis=1))
    q = local[near]
    world = q @ rb.T + tb
    d, face = sb.distances(q)
    inside = sb.inside(q) & (d > FLUSH_DISTANCE) if len(q) else np.zeros(0, dtype=bool)
    nb = sb.face_normals()[face] @ rb.T  # world normals of b at the nearest points
    na = sa.normals[near] @ ra.T
    parallel = (d <= grow) & (np.abs(np.einsum("ij,ij->i", na, nb)) >= _COS)
    # b pushes a away from itself: b's face normal, signed towards a's side of the face.
    centre_a = ra @ (0.5 * (sa.lo + sa.hi)) + ta
    sign = np.sign(np.einsum("ij,ij->i", centre_a - world, nb))
    push = nb * np.where(sign == 0, 1.0, sign)[:, None]
    return _Side(world, sa.areas[near], d, inside, parallel, push)


def _overlap_volume(
    si: PartSurface, ri: np.ndarray, ti: np.ndarray, sj: PartSurface, rj: np.ndarray, tj: np.ndarray
) -> float:
    """Intersection volume of two posed closed-or-open surfaces (see the module docstring)."""
    rel_r = rj.T @ ri  # i's canonical frame -> j's
    rel_t = rj.T @ (ti - tj)
    if si.closed and sj.closed:
        import manifold3d

        def solid(s: PartSurface) -> manifold3d.Manifold:
            mesh = manifold3d.Mesh(vert_properties=s.vertices.astype(np.float32),
                                   tri_verts=s.faces.astype(np.uint32))
            return manifold3d.Manifold(mesh)

        a, b = solid(si), solid(sj)
        if a.status() == manifold3d.Error.NoError and b.status() == manifold3d.Error.NoError:
            moved = a.transform(np.column_stack([rel_r, rel_t]))
            return float(max((moved ^ b).volume(), 0.0))
    corners = np.array([[x, y, z] for x in (si.lo[0], si.hi[0]) for y in (si.lo[1], si.hi[1])
                        for z in (si.lo[2], si.hi[2])]) @ rel_r.T + rel_t
    lo = np.maximum(corners.min(axis=0), sj.lo)
    hi = np.minimum(corners.max(axis=0), sj.hi)
    if np.any(hi <= lo):
        return 0.0
    k = VOLUME_GRID
    cells = np.stack(np.meshgrid(*[np.arange(k)] * 3, indexing="ij"), axis=-1).reshape(-1, 3)
    offset = np.random.default_rng(0).random(cells.shape)
    pts = lo + (cells + offset) / k * (hi - lo)
    in_j = sj.inside(pts)
    if not in_j.any():
        return 0.0
    in_i = np.zeros(len(pts), dtype=bool)
    in_i[in_j] = si.inside((pts[in_j] - rel_t) @ rel_r)
    return float(np.prod(hi - lo) * in_i.mean())


def pair_geometry(
    si: PartSurface, pose_i: np.ndarray, sj: PartSurface, pose_j: np.ndarray,
    contact_distance: float, with_volume: bool = True,
) -> PairGeometry | None:
    """How the surfaces of two parts posed by ``pose_i``, ``pose_j`` ``(7,)`` meet; None when they
    are farther apart than ``contact_distance``."""
    ri, rj = P.quat_to_matrix(pose_i[3:]), P.quat_to_matrix(pose_j[3:])
    ti, tj = np.asarray(pose_i[:3], np.float64), np.asarray(pose_j[:3], np.float64)
    a = _side(si, ri, ti, sj, rj, tj, contact_distance)
    b = _side(sj, rj, tj, si, ri, ti, contact_distance)
    min_distance = float(min(a.dist.min(initial=np.inf), b.dist.min(initial=np.inf)))
    if min_distance > contact_distance:
        return None
    geom = PairGeometry(min_distance=0.0 if (a.inside.any() or b.inside.any()) else min_distance)
    geom.depth = float(max(a.dist[a.inside].max(initial=0.0), b.dist[b.inside].max(initial=0.0)))
    if with_volume and geom.depth > 0.0:
        volume = _overlap_volume(si, ri, ti, sj, rj, tj)
        geom.overlap_fraction = min(1.0, volume / min(si.volume, sj.volume))
    # Joined surface: face on face, or reaching into the other part (a dowel in its hole, a
    # tenon in its mortise: the overlap a real joint has).
    face_a = a.parallel | a.inside
    face_b = b.parallel | b.inside
    area_a, area_b = float(a.areas[face_a].sum()), float(b.areas[face_b].sum())
    geom.contact_area = min(area_a, area_b)
    # Support: every sample in contact can be pushed on, in the direction of the other surface's
    # normal; b's samples push i the other way. Spread over each side separately, so a rim
    # resting on a face (an open tube's end) keeps the pushes of both sides.
    k = CONTACT_POINTS_PER_PATCH
    close_a, close_b = np.flatnonzero(a.dist <= contact_distance), np.flatnonzero(b.dist <= contact_distance)
    pick_a, pick_b = close_a[_spread(a.world[close_a], k)], close_b[_spread(b.world[close_b], k)]
    joint_pts, joint_areas = np.zeros((0, 3)), np.zeros(0)
    if geom.contact_area > 0.0:
        pts = np.concatenate([a.world[face_a], b.world[face_b]])
        areas = np.concatenate([a.areas[face_a], b.areas[face_b]])
        joint_pts, joint_areas = _joint_points(pts, areas * geom.contact_area / max(areas.sum(), 1e-30), k)
    geom.patch_i = ContactPatch(
        np.concatenate([a.world[pick_a], b.world[pick_b]]),
        np.concatenate([a.push[pick_a], -b.push[pick_b]]),
        joint_pts, joint_areas,
    )
    return geom


def ground_patch(surface: PartSurface, pose: np.ndarray, ground_distance: float) -> ContactPatch | None:
    """Contact of a posed part with the floor z = 0 (the floor pushes up, holds nothing), or None."""
    rot = P.quat_to_matrix(pose[3:])
    world = surface.points @ rot.T + pose[:3]
    on = np.flatnonzero(world[:, 2] <= ground_distance)
    if not len(on):
        return None
    pick = on[_spread(world[on], 2 * CONTACT_POINTS_PER_PATCH)]
    up = np.tile([0.0, 0.0, 1.0], (len(pick), 1))
    return ContactPatch(world[pick], up, np.zeros((0, 3)), np.zeros(0))


def candidate_pairs(
    surfaces: list[PartSurface], poses: np.ndarray, indices: list[int], grow: float
) -> list[tuple[int, int]]:
    """Part pairs whose world bounding boxes, grown by ``grow``, overlap."""
    boxes = {}
    for i in indices:
        s = surfaces[i]
        rot = P.quat_to_matrix(poses[i, 3:])
        centre = rot @ (0.5 * (s.lo + s.hi)) + poses[i, :3]
        half = np.abs(rot) @ (0.5 * (s.hi - s.lo)) + grow
        boxes[i] = (centre - half, centre + half)
    out = []
    for k, i in enumerate(indices):
        for j in indices[k + 1:]:
            if np.all(boxes[i][0] <= boxes[j][1]) and np.all(boxes[j][0] <= boxes[i][1]):
                out.append((min(i, j), max(i, j)))
    return sorted(out)


def surface_query(
    surfaces: list[PartSurface],
    poses: np.ndarray,
    indices: list[int] | None = None,
    contact_distance: float = 0.005,
    ground_distance: float = 0.005,
    with_volume: bool = True,
) -> SurfaceQuery:
    """Every pair geometry and floor contact of the posed parts ``indices`` (default all).

    Args:
        surfaces: per part its :class:`PartSurface`.
        poses: ``(N, 7)`` world poses (wxyz).
        contact_distance: surfaces closer than this are in contact.
        ground_distance: samples lower than this touch the floor.
        with_volume: also measure overlap volumes (the refinement's inner loop skips them).
    """
    poses = np.asarray(poses, dtype=np.float64)
    idx = sorted(int(i) for i in (range(len(surfaces)) if indices is None else indices))
    result = SurfaceQuery(idx, lowest_z=np.full(len(surfaces), np.nan))
    for i in idx:
        rot = P.quat_to_matrix(poses[i, 3:])
        result.lowest_z[i] = float((surfaces[i].vertices @ rot[2]).min() + poses[i, 2])
        patch = ground_patch(surfaces[i], poses[i], ground_distance)
        if patch is not None:
            result.ground[i] = patch
    for i, j in candidate_pairs(surfaces, poses, idx, contact_distance):
        geom = pair_geometry(surfaces[i], poses[i], surfaces[j], poses[j], contact_distance, with_volume)
        if geom is not None:
            result.pairs[(i, j)] = geom
    return result
