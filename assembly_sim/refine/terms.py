"""The terms a part's refinement minimises, as weighted point-to-plane residuals.

One part moves; the parts around it and the floor stay put. Each term is a set of residuals
``r_k`` (signed clearances minus their target, in length units) with a weight and a row of the
Jacobian with respect to a small move of the moving part, ``(dt, dw)``: a translation and a
rotation vector about the part's centre (its canonical origin). A point ``p`` of the moving part
then moves by ``dt + dw x (p - c)``, so a clearance measured along the unit direction ``n``
changes by ``n . dt + ((p - c) x n) . dw`` (point-to-plane ICP).

Clearances are measured on the judge's own surfaces (the repaired meshes and their dense
samples, :class:`~assembly_sim.physics.surface.PartSurface`), both ways: the moving part's
samples against each fixed surface, and the fixed part's samples against the moving surface (a
corner of the fixed part poking into the moving one is pushed out as well).

- **Penetration**: a pair that overlaps (samples inside the other part, by the judge's winding
  number rule) is separated along one direction: of the parts' own axes and the line between
  their centres, the one along which the least translation takes every sample out (a minimum
  translation vector, measured with rays). The nearest surface will not do for thin parts: a
  corner more than half-way through a panel is nearest to the far face and would be pulled on
  through. The direction is chosen once per pair and kept while the part is refined (the
  caller's ``directions``), so the cost does not jump as samples change sides. A sample inside
  has the clearance minus its way out along that direction, and is pushed out to
  ``clearance``; samples outside but closer than that are pushed out along the nearest
  surface's normal.
  Penetration samples weigh at least the mean sample area, so the mesh corners (vertices, of
  area 0), where a part pokes deepest, count.
- **Contact**: a sample within ``capture`` of the other surface whose face is parallel to it
  (within ``parallel_deg``) and farther than ``hold`` is pulled to ``hold``: a near-contact
  closed into a face contact (nearer faces already are one, and are left alone). Its
  weight fades with the distance (a far face is a weak pull, so an accidental neighbour does not
  drag a part off).
- **Floor** (z = 0): samples below the floor are pushed up to it; a part that stands on the
  floor has its downward-facing samples near the floor pulled onto it.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from assembly_sim.physics.surface import PartSurface
from assembly_sim.physics.surface_query import FLUSH_DISTANCE
from assembly_sim.refine.queries import queries

VERTICAL_COS = float(np.cos(np.radians(10.0)))
MAX_BOOST = 50.0


@dataclass
class Posed:
    """A part's surface at a pose: rotation ``rot`` ``(3, 3)`` and translation ``t`` ``(3,)``."""

    surface: PartSurface
    rot: np.ndarray
    t: np.ndarray

    @functools.cached_property
    def world_points(self) -> np.ndarray:
        """``(S, 3)`` the samples in the world (computed once per pose)."""
        return self.surface.points @ self.rot.T + self.t

    @functools.cached_property
    def world_normals(self) -> np.ndarray:
        """``(S, 3)`` the samples' normals in the world."""
        return self.surface.normals @ self.rot.T

    @property
    def centre(self) -> np.ndarray:
        """World centre of the part's bounding box."""
        return self.rot @ (0.5 * (self.surface.lo + self.surface.hi)) + self.t

    def box(self, grow: float) -> tuple[np.ndarray, np.ndarray]:
        """World axis-aligned bounding box, grown by ``grow``."""
        s = self.surface
        half = np.abs(self.rot) @ (0.5 * (s.hi - s.lo)) + grow
        return self.centre - half, self.centre + half


@dataclass(frozen=True)
class TermSettings:
    """The parts of :class:`~assembly_sim.refine.config.RefineConfig` the terms read."""

    clearance: float
    hold: float
    capture: float
    cos_parallel: float
    penetration_weight: float
    contact_weight: float
    floor_weight: float
    contact_share: float
    contact_distance: float
    floor_capture: float


def plane_rows(points: np.ndarray, centre: np.ndarray, n: np.ndarray) -> np.ndarray:
    """``(M, 6)`` Jacobian rows ``[n, (p - c) x n]`` of clearances along ``n`` ``(M, 3)`` at
    ``points`` ``(M, 3)`` for a move of their part about ``centre`` ``(3,)`` (see the module
    docstring). The cross product written out: ``np.cross`` costs more than the product itself
    on the refinement's small arrays."""
    r = points - centre
    out = np.empty((len(n), 6))
    out[:, :3] = n
    out[:, 3] = r[:, 1] * n[:, 2] - r[:, 2] * n[:, 1]
    out[:, 4] = r[:, 2] * n[:, 0] - r[:, 0] * n[:, 2]
    out[:, 5] = r[:, 0] * n[:, 1] - r[:, 1] * n[:, 0]
    return out


def _tukey(r: np.ndarray, c: float) -> tuple[np.ndarray, np.ndarray]:
    """Tukey's biweight of residuals ``r`` with scale ``c``: its loss and its IRLS weight.

    The loss grows like ``r^2 / 2`` near 0 and levels off at ``c^2 / 6``: a near-contact pulls
    hardest when close and not at all beyond ``c``.
    """
    u = np.clip(np.abs(r) / c, 0.0, 1.0)
    return c * c / 6.0 * (1.0 - (1.0 - u * u) ** 3), (1.0 - u * u) ** 2


@dataclass
class _Side:
    """Samples of one part near another's surface, measured in the other's canonical frame."""

    world: np.ndarray  # (S, 3) world sample positions
    local: np.ndarray  # (S, 3) the same in the other part's frame
    sd: np.ndarray  # (S,) signed distance to the other surface (negative inside)
    n: np.ndarray  # (S, 3) unit world direction in which the clearance grows
    inside: np.ndarray  # (S,) bool
    facing: np.ndarray  # (S,) the sample's face faces the other surface there (parallel, opposed)
    areas: np.ndarray  # (S,)


def near_samples(a: Posed, b: Posed, grow: float, cos_parallel: float) -> _Side | None:
    """Samples of ``a`` within ``grow`` of ``b``'s surface, measured against it."""
    world = a.world_points
    sb = b.surface
    lo, hi = b.box(grow)  # b's world box first: cheap, and most samples of a are far from b
    near = np.flatnonzero(np.all((world >= lo) & (world <= hi), axis=1))
    if not len(near):
        return None
    local = (world[near] - b.t) @ b.rot
    inner = np.all((local >= sb.lo - grow) & (local <= sb.hi + grow), axis=1)
    near, local = near[inner], local[inner]
    if not len(near):
        return None
    qb = queries(sb)
    d, face, closest = qb.closest(local)
    close = d <= grow
    if not close.any():
        return None
    near, d, face, closest, q = near[close], d[close], face[close], closest[close], local[close]
    inside = qb.inside(q) & (d > FLUSH_DISTANCE)
    face_n = qb.face_normals[face]
    # Clearance grows along b's face normal outside b (signed to a's side of the face; the
    # direction to the nearest point would turn sideways at b's edges), and towards the nearest
    # surface inside it (the pair's direction replaces that, see separation).
    side_of = np.sign(np.einsum("ij,ij->i", q - closest, face_n))
    n = face_n * np.where(side_of == 0, 1.0, side_of)[:, None]
    towards = (closest - q) / np.maximum(d, 1e-30)[:, None]
    n = np.where(inside[:, None], towards, n) @ b.rot.T
    # Facing: parallel with opposed outward normals (the judge's test takes either sign; here
    # faces side by side in one plane, like a top's edge flush with a side panel, must not pull).
    facing = -np.einsum("ij,ij->i", a.world_normals[near], face_n @ b.rot.T) >= cos_parallel
    return _Side(world[near], q, np.where(inside, -d, d), n, inside, facing, a.surface.areas[near])


def _ways_out(side: _Side, b: Posed, direction: np.ndarray) -> np.ndarray:
    """How far each inside sample of ``side`` must move along world ``direction`` to leave ``b``."""
    pts = side.local[side.inside]
    way = queries(b.surface).ray_exit(pts, b.rot.T @ direction)
    return np.where(np.isfinite(way), way, -side.sd[side.inside])  # no hit (an open mesh): nearest


def separation(a: Posed, b: Posed, sa: _Side | None, sb: _Side | None) -> np.ndarray:
    """The direction ``a`` leaves ``b`` along with the least translation (see the module docstring)."""
    line = a.centre - b.centre
    length = float(np.linalg.norm(line))
    line = line / length if length > 1e-9 else np.array([0.0, 0.0, 1.0])
    # Each axis pointing away from b's centre: a part settles on the side of the other that it
    # is on, never through it.
    axes = [a.rot[:, k] for k in range(3)] + [b.rot[:, k] for k in range(3)]
    candidates = [line] + [v if v @ line >= 0 else -v for v in axes]
    best, best_need = line, np.inf
    for d in candidates:
        need = 0.0
        if sa is not None and sa.inside.any():
            need = max(need, float(_ways_out(sa, b, d).max()))
        if sb is not None and sb.inside.any():
            need = max(need, float(_ways_out(sb, a, -d).max()))
        if need < best_need - 1e-6:
            best, best_need = d, need
    # Nearly vertical is vertical: a part squeezed between the floor (straight up) and a part
    # above it along a slightly tilted direction would otherwise slide sideways without end.
    if abs(best[2]) >= VERTICAL_COS:
        best = np.array([0.0, 0.0, float(np.sign(best[2]))])
    return best


def apply_direction(side: _Side, other: Posed, direction: np.ndarray) -> None:
    """Inside samples: clearance minus the way out along ``direction``, growing along it."""
    if side.inside.any():
        side.sd[side.inside] = -_ways_out(side, other, direction)
        side.n[side.inside] = direction


@dataclass
class Block:
    """Residuals of samples of one part measured against another part (or the floor).

    Attributes:
        parts: the one or two part indices the residuals depend on.
        rows: per part in ``parts``, the ``(M, 6)`` Jacobian rows for its move ``(dt, dw)``.
        r: ``(M,)`` clearance minus its target.
        w: ``(M,)`` Gauss-Newton (IRLS) weights.
        loss: ``(M,)`` the objective's terms (see :func:`_tukey`).
    """

    parts: tuple[int, ...]
    rows: tuple[np.ndarray, ...]
    r: np.ndarray
    w: np.ndarray
    loss: np.ndarray


def _block(side: _Side, i: int, ci: np.ndarray, j: int, cj: np.ndarray, s: TermSettings,
           unit_area: float, part_area: float) -> Block:
    """Penetration and contact residuals of samples of part ``i`` measured against part ``j``.

    Moving ``i`` by ``(dt, dw)`` about its centre ``ci`` moves a sample ``p`` by
    ``dt + dw x (p - ci)``; moving ``j`` moves it by minus that about ``cj``, relative to ``j``.
    """
    # Outside, only a face on a face is too close: an edge or a corner beside a face is not.
    pen = side.inside | (side.facing & (side.sd < s.clearance))
    contact = side.facing & (side.sd > s.hold) & (side.sd < s.capture) & (side.areas > 0)
    keep = pen | contact
    r = np.where(pen, side.sd - s.clearance, side.sd - s.hold)
    w, loss = np.zeros(len(r)), np.zeros(len(r))
    w[pen] = s.penetration_weight * np.maximum(side.areas[pen], unit_area)
    loss[pen] = 0.5 * w[pen] * r[pen] ** 2
    rho, fade = _tukey(r[contact], s.capture - s.hold)
    boost = _boost(s, part_area, float(side.areas[contact].sum()))
    w[contact] = boost * s.contact_weight * side.areas[contact] * fade
    loss[contact] = boost * s.contact_weight * side.areas[contact] * rho
    n, p = side.n[keep], side.world[keep]
    rows_i = plane_rows(p, ci, n)
    rows_j = -plane_rows(p, cj, n)
    return Block((i, j), (rows_i, rows_j), r[keep], w[keep], loss[keep])


def _boost(s: TermSettings, part_area: float, contact_area: float) -> float:
    """How much more a near contact's samples weigh: a joint is a small part of a part's surface
    (a leg's end under a seat), so it weighs as if it were at least ``contact_share`` of the
    (smaller) part's area, or the anchor would hold the part off it."""
    return float(np.clip(s.contact_share * part_area / max(contact_area, 1e-12), 1.0, MAX_BOOST))


def unit_area(surface: PartSurface) -> float:
    """The mean area a sample of ``surface`` stands for (the least weight of a penetrating sample)."""
    return float(surface.area / max(np.count_nonzero(surface.areas), 1))


@dataclass
class PairState:
    """What a pair's residuals say about it: ``depth`` (the deepest way out of a sample inside
    the other part, along the pair's direction), ``facing_area`` (area of samples of either
    part in face contact within the judge's contact distance) and ``gap`` (the smallest
    clearance of a sample facing the other part: inf when none faces it within the capture)."""

    depth: float = 0.0
    facing_area: float = 0.0
    gap: float = float("inf")

    @property
    def open(self) -> bool:
        """A near contact not yet closed: faces facing each other, none within the contact distance."""
        return self.facing_area == 0.0 and np.isfinite(self.gap)


def pair_blocks(
    i: int, a: Posed, j: int, b: Posed, s: TermSettings, directions: dict[tuple[int, int], np.ndarray]
) -> tuple[list[Block], PairState | None]:
    """The residual blocks of the pair ``(i, j)`` both ways, or ``([], None)`` when apart.

    ``directions[(i, j)]`` is the direction ``i`` leaves ``j`` along; chosen (and stored) when the
    pair is first found overlapping.
    """
    alo, ahi = a.box(s.capture)
    blo, bhi = b.box(s.capture)
    if np.any(alo > bhi) or np.any(blo > ahi):
        return [], None
    sa = near_samples(a, b, s.capture, s.cos_parallel)
    sb = near_samples(b, a, s.capture, s.cos_parallel)
    if sa is None and sb is None:
        return [], None
    if any(x is not None and x.inside.any() for x in (sa, sb)):
        if (i, j) not in directions:
            directions[(i, j)] = separation(a, b, sa, sb)
        if sa is not None:
            apply_direction(sa, b, directions[(i, j)])
        if sb is not None:
            apply_direction(sb, a, -directions[(i, j)])
    state = PairState()
    blocks = []
    for side, (x, px, y, py) in ((sa, (i, a, j, b)), (sb, (j, b, i, a))):
        if side is None:
            continue
        state.depth = max(state.depth, float(-side.sd.min(initial=0.0)))
        state.facing_area += float(side.areas[side.facing & (side.sd <= s.contact_distance)].sum())
        state.gap = min(state.gap, float(side.sd[side.facing & (side.sd > 0)].min(initial=np.inf)))
        blocks.append(_block(side, x, px.t, y, py.t, s, unit_area(px.surface),
                             min(a.surface.area, b.surface.area)))
    return blocks, state


def floor_block(i: int, part: Posed, s: TermSettings, grounded: bool) -> Block:
    """Floor residuals of part ``i``: below the floor pushed up; a grounded part's downward faces
    near the floor pulled down onto it."""
    world = part.world_points
    z = world[:, 2]
    below = z < 0.0
    down = part.world_normals[:, 2] <= -s.cos_parallel
    # No dead zone at the floor: a part that stands on it stays on it (what moves to close a
    # gap above it is the part above).
    pull = grounded & down & (z > s.clearance) & (z < s.floor_capture) & (part.surface.areas > 0)
    keep = below | pull
    up = np.tile([0.0, 0.0, 1.0], (int(keep.sum()), 1))
    rows = plane_rows(world[keep], part.t, up)
    r = np.where(below, z, z - s.clearance)
    rho, fade = _tukey(r, s.floor_capture - s.clearance)
    pen_w = s.penetration_weight * np.maximum(part.surface.areas, unit_area(part.surface))
    pull_w = _boost(s, part.surface.area, float(part.surface.areas[pull].sum())) * s.floor_weight
    w = np.where(below, pen_w, pull_w * part.surface.areas * fade)
    loss = np.where(below, 0.5 * pen_w * z**2, pull_w * part.surface.areas * rho)
    return Block((i,), (rows,), r[keep], w[keep], loss[keep])
