"""Interpenetration and contact of posed part surfaces, pair by pair.

For each pair of parts whose bounding boxes (grown by the contact distance) meet, the samples of
each surface (:mod:`~assembly_sim.physics.surface`) are tested against the other surface, in the
other part's canonical frame (one rigid transform of the samples, no mesh is moved):

- **Penetration depth**: the largest distance to the other surface of a sample that lies inside
  it (winding number ``|w| > 0.5``), both ways. Flush faces give ~0.
- **Overlap volume**: exact (manifold3d boolean intersection) when both meshes are closed;
  otherwise the inside-both fraction of a stratified point set (10^3) in the overlap of the two
  boxes (generalised winding numbers), only computed when some sample is inside the other surface.

libigl rebuilds its trees on every call (about 70 ms for a 26 000-face real part), so the distance
and inside queries of every pair are batched, one call per surface.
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
VOLUME_GRID = 10
PARALLEL_COS = float(np.cos(np.radians(CONTACT_ANGLE_DEG)))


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


@dataclass
class PairCache:
    """Pair geometries measured before, for queries of one list of surfaces that move few parts
    at a time (a part tried at several poses): a pair whose two poses are unchanged, bit for
    bit, is not measured again. Per pair: the bytes of its two poses and settings, and its
    geometry (None when apart)."""

    entries: dict[tuple[int, int], tuple[bytes, PairGeometry | None]] = field(default_factory=dict)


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


def _near(sa: PartSurface, ra: np.ndarray, ta: np.ndarray, sb: PartSurface, rb: np.ndarray, tb: np.ndarray,
          grow: float) -> tuple[np.ndarray, np.ndarray]:
    """Indices of ``a``'s samples inside ``b``'s box grown by ``grow``, and those samples in ``b``'s
    canonical frame."""
    local = sa.points @ (rb.T @ ra).T + rb.T @ (ta - tb)
    near = np.flatnonzero(np.all((local >= sb.lo - grow) & (local <= sb.hi + grow), axis=1))
    return near, local[near]


def _batched(surface: PartSurface, chunks: list[np.ndarray]) -> list[tuple]:
    """Distance, nearest face and inside flag of each chunk of query points ``(Q, 3)`` (canonical
    frame): one call per surface, since libigl rebuilds its trees on every call (about 70 ms for
    a 26 000-face part)."""
    sizes = [len(c) for c in chunks]
    q = np.concatenate(chunks) if chunks else np.zeros((0, 3))
    d, face = surface.distances(q)
    ins = surface.inside(q) if len(q) else np.zeros(0, dtype=bool)
    out, start = [], 0
    for n in sizes:
        out.append((d[start:start + n], face[start:start + n], ins[start:start + n]))
        start += n
    return out


def _side(sa: PartSurface, ra: np.ndarray, ta: np.ndarray, sb: PartSurface, rb: np.ndarray, tb: np.ndarray,
          grow: float, near: np.ndarray, q: np.ndarray, d: np.ndarray, face: np.ndarray,
          ins: np.ndarray) -> _Side:
    world = q @ rb.T + tb
    inside = ins & (d > FLUSH_DISTANCE)
    nb = sb.face_normals()[face] @ rb.T  # world normals of b at the nearest points
    na = sa.normals[near] @ ra.T
    parallel = (d <= grow) & (np.abs(np.einsum("ij,ij->i", na, nb)) >= PARALLEL_COS)
    # b pushes a away from itself: b's face normal, signed towards a's side of the face.
    centre_a = ra @ (0.5 * (sa.lo + sa.hi)) + ta
    sign = np.sign(np.einsum("ij,ij->i", centre_a - world, nb))
    push = nb * np.where(sign == 0, 1.0, sign)[:, None]
    return _Side(world, sa.areas[near], d, inside, parallel, push)


def _solid_overlap(si: PartSurface, sj: PartSurface, rel_r: np.ndarray, rel_t: np.ndarray) -> float | None:
    """Exact intersection volume of two closed surfaces (``i`` moved into ``j``'s frame), or None."""
    import manifold3d

    def solid(s: PartSurface) -> manifold3d.Manifold:
        return manifold3d.Manifold(manifold3d.Mesh(vert_properties=s.vertices.astype(np.float32),
                                                   tri_verts=s.faces.astype(np.uint32)))

    a, b = solid(si), solid(sj)
    if a.status() != manifold3d.Error.NoError or b.status() != manifold3d.Error.NoError:
        return None
    return float(max((a.transform(np.column_stack([rel_r, rel_t])) ^ b).volume(), 0.0))


def _overlap_grid(si: PartSurface, sj: PartSurface, rel_r: np.ndarray, rel_t: np.ndarray):
    """The stratified points (``j``'s frame) in the overlap of the two boxes, and its volume."""
    corners = np.array([[x, y, z] for x in (si.lo[0], si.hi[0]) for y in (si.lo[1], si.hi[1])
                        for z in (si.lo[2], si.hi[2])]) @ rel_r.T + rel_t
    lo = np.maximum(corners.min(axis=0), sj.lo)
    hi = np.minimum(corners.max(axis=0), sj.hi)
    if np.any(hi <= lo):
        return np.zeros((0, 3)), 0.0
    k = VOLUME_GRID
    cells = np.stack(np.meshgrid(*[np.arange(k)] * 3, indexing="ij"), axis=-1).reshape(-1, 3)
    offset = np.random.default_rng(0).random(cells.shape)
    return lo + (cells + offset) / k * (hi - lo), float(np.prod(hi - lo))


def _overlap_volumes(surfaces: list[PartSurface], frames: dict, pairs: list[tuple[int, int]]) -> dict:
    """Intersection volume of each pair (see the module docstring), the open pairs' winding-number
    tests batched per surface."""
    out: dict[tuple[int, int], float] = {}
    grids: dict[tuple[int, int], tuple] = {}
    for i, j in pairs:
        (ri, ti), (rj, tj) = frames[i], frames[j]
        rel_r, rel_t = rj.T @ ri, rj.T @ (ti - tj)  # i's canonical frame -> j's
        if surfaces[i].closed and surfaces[j].closed:
            exact = _solid_overlap(surfaces[i], surfaces[j], rel_r, rel_t)
            if exact is not None:
                out[(i, j)] = exact
                continue
        pts, box = _overlap_grid(surfaces[i], surfaces[j], rel_r, rel_t)
        grids[(i, j)] = (pts, box, rel_r, rel_t)
    in_j = _inside_batched(surfaces, {pair: (pair[1], g[0]) for pair, g in grids.items()})
    back = {pair: (pair[0], (g[0][in_j[pair]] - g[3]) @ g[2]) for pair, g in grids.items()}
    in_i = _inside_batched(surfaces, back)
    for pair, (pts, box, _, _) in grids.items():
        out[pair] = box * float(in_i[pair].sum()) / max(len(pts), 1)
    return out


def _inside_batched(surfaces: list[PartSurface], queries: dict) -> dict:
    """Per key, whether its points ``(Q, 3)`` lie inside its surface: ``{key: (part, points)}``."""
    by_part: dict[int, list] = {}
    for key, (part, pts) in queries.items():
        by_part.setdefault(part, []).append((key, pts))
    out = {}
    for part, items in by_part.items():
        sizes = [len(p) for _, p in items]
        pts = np.concatenate([p for _, p in items])
        flags = surfaces[part].inside(pts) if len(pts) else np.zeros(0, dtype=bool)
        start = 0
        for (key, _), n in zip(items, sizes, strict=True):
            out[key] = flags[start:start + n]
            start += n
    return out


def _geometry(a: _Side, b: _Side, contact_distance: float) -> PairGeometry | None:
    """The pair's geometry from both sides (``a``: i's samples near j; ``b``: j's near i), its
    overlap volume still to be measured."""
    min_distance = float(min(a.dist.min(initial=np.inf), b.dist.min(initial=np.inf)))
    if min_distance > contact_distance:
        return None
    geom = PairGeometry(min_distance=0.0 if (a.inside.any() or b.inside.any()) else min_distance)
    geom.depth = float(max(a.dist[a.inside].max(initial=0.0), b.dist[b.inside].max(initial=0.0)))
    # Joined surface: face on face, or reaching into the other part (a dowel in its hole, a
    # tenon in its mortise: the overlap a real joint has).
    face_a = a.parallel | a.inside
    face_b = b.parallel | b.inside
    geom.contact_area = min(float(a.areas[face_a].sum()), float(b.areas[face_b].sum()))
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


def _pairs_geometry(
    surfaces: list[PartSurface], frames: dict, pairs: list[tuple[int, int]], contact_distance: float,
    with_volume: bool,
) -> dict[tuple[int, int], PairGeometry]:
    """:class:`PairGeometry` of each pair within the contact distance; the distance and inside
    queries are batched per surface."""
    near = {}
    for i, j in pairs:
        for a, b in ((i, j), (j, i)):
            near[(a, b)] = _near(surfaces[a], *frames[a], surfaces[b], *frames[b], contact_distance)
    results = {}
    for part in {b for _, b in near}:
        keys = [key for key in near if key[1] == part]
        for key, res in zip(keys, _batched(surfaces[part], [near[key][1] for key in keys]), strict=True):
            results[key] = res
    out = {}
    for i, j in pairs:
        sides = [_side(surfaces[a], *frames[a], surfaces[b], *frames[b], contact_distance, *near[(a, b)],
                       *results[(a, b)]) for a, b in ((i, j), (j, i))]
        geom = _geometry(sides[0], sides[1], contact_distance)
        if geom is not None:
            out[(i, j)] = geom
    if with_volume:
        deep = [pair for pair, g in out.items() if g.depth > 0.0]
        for pair, volume in _overlap_volumes(surfaces, frames, deep).items():
            i, j = pair
            out[pair].overlap_fraction = min(1.0, volume / min(surfaces[i].volume, surfaces[j].volume))
    return out


def _frame(pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return P.quat_to_matrix(pose[3:]), np.asarray(pose[:3], np.float64)


def pair_geometry(
    si: PartSurface, pose_i: np.ndarray, sj: PartSurface, pose_j: np.ndarray,
    contact_distance: float, with_volume: bool = True,
) -> PairGeometry | None:
    """How the surfaces of two parts posed by ``pose_i``, ``pose_j`` ``(7,)`` meet; None when they
    are farther apart than ``contact_distance``."""
    frames = {0: _frame(np.asarray(pose_i, np.float64)), 1: _frame(np.asarray(pose_j, np.float64))}
    return _pairs_geometry([si, sj], frames, [(0, 1)], contact_distance, with_volume).get((0, 1))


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
    """Part pairs whose oriented bounding boxes, grown by ``grow``, overlap (FCL's broadphase)."""
    from assembly_sim.physics.proximity import candidate_part_pairs

    rotations = P.quat_to_matrix(poses[:, 3:])
    return candidate_part_pairs(surfaces, rotations, poses[:, :3], indices, grow)


def surface_query(
    surfaces: list[PartSurface],
    poses: np.ndarray,
    indices: list[int] | None = None,
    contact_distance: float = 0.005,
    ground_distance: float = 0.005,
    with_volume: bool = True,
    cache: PairCache | None = None,
) -> SurfaceQuery:
    """Every pair geometry and floor contact of the posed parts ``indices`` (default all).

    Args:
        surfaces: per part its :class:`PartSurface`.
        poses: ``(N, 7)`` world poses (wxyz).
        contact_distance: surfaces closer than this are in contact.
        ground_distance: samples lower than this touch the floor.
        with_volume: also measure overlap volumes (the refinement's inner loop skips them).
        cache: pairs measured by earlier queries of the same ``surfaces`` (read and extended):
            the same geometries, measured once.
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
    frames = {i: _frame(poses[i]) for i in idx}
    pairs = candidate_pairs(surfaces, poses, idx, contact_distance)
    if cache is None:
        result.pairs = _pairs_geometry(surfaces, frames, pairs, contact_distance, with_volume)
        return result
    settings = np.array([contact_distance, with_volume], dtype=np.float64).tobytes()
    keys = {(i, j): poses[i].tobytes() + poses[j].tobytes() + settings for i, j in pairs}
    todo = [pair for pair in pairs if cache.entries.get(pair, (None,))[0] != keys[pair]]
    fresh = _pairs_geometry(surfaces, frames, todo, contact_distance, with_volume)
    for pair in todo:
        cache.entries[pair] = (keys[pair], fresh.get(pair))
    result.pairs = {pair: cache.entries[pair][1] for pair in pairs if cache.entries[pair][1] is not None}
    return result
