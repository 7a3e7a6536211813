"""A part's surface: its own mesh, repaired, with dense area-weighted samples.

The collision hulls over-approximate concave parts (a real chair's side frame: CoACD hulls hold
1.7x its volume), so the geometric questions (interpenetration, contact) are answered on the
surface instead (DESIGN "Physics validation"). Real meshes (IKEA-Manual) are mostly not closed:
faces are duplicated (often once per side, which cancels every winding number), vertices are not
shared, shells are left open. :func:`repair_mesh` undoes what can be undone without changing the
geometry: it merges coincident vertices, drops duplicate faces (in either orientation) and
degenerate ones, and orients every shell consistently outwards. A mesh closed after that gets
exact answers (manifold booleans, exact winding numbers); an open one gets the generalised
winding number (``|w| > 0.5`` is inside), which degrades gracefully near the holes.

Samples: every mesh vertex (corners are where a part pokes deepest) plus area-weighted random
points, about one per ``SAMPLE_SPACING**2`` of area (at least ``MIN_SAMPLES``, at most
``MAX_SAMPLES``), each carrying the area it stands for and the outward normal of its face. The
sampling is seeded by the mesh's content, so the same part always gets the same samples.
Surfaces are memoised per process by a content hash of the mesh, like the collision shapes, up to
256 MiB of them.
"""

from __future__ import annotations

import hashlib
import os
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
import trimesh

SAMPLE_SPACING = 0.008
MIN_SAMPLES = 400
MAX_SAMPLES = 12000
# Relative to the mesh's bounding-box diagonal: vertices closer than this are one vertex.
MERGE_TOLERANCE = 1e-6
EXACT_WINDING_FACES = 64
# The memo is bounded by its bytes, not its entries: a panel's surface holds 50x a leg's samples,
# so a count bound would hold far more memory on storage units than on chairs.
_MEMO_BYTES = 256 * 2**20


@dataclass(frozen=True)
class PartSurface:
    """The repaired surface of one part in its canonical frame, with samples.

    Attributes:
        key: content hash of the input mesh.
        vertices: ``(V, 3)`` float64 repaired mesh vertices.
        faces: ``(F, 3)`` int64 triangles, every shell wound outwards.
        closed: the repaired mesh is watertight and consistently wound (exact answers).
        volume: enclosed volume (exact for closed meshes; for open ones estimated from the
            generalised winding number on a stratified point set in the bounding box; a part
            that encloses nothing, a single-sided panel, counts as a 1 mm slab of its area).
        com: ``(3,)`` centre of the enclosed volume (of the surface for a part enclosing nothing).
        area: total surface area.
        points: ``(S, 3)`` surface samples (all vertices first, then area-weighted points).
        normals: ``(S, 3)`` unit outward normal of each sample's face.
        areas: ``(S,)`` surface area each sample stands for (sums to ``area``).
        lo, hi: ``(3,)`` bounding-box corners.
    """

    key: str
    vertices: np.ndarray
    faces: np.ndarray
    closed: bool
    volume: float
    com: np.ndarray
    area: float
    points: np.ndarray
    normals: np.ndarray
    areas: np.ndarray
    lo: np.ndarray
    hi: np.ndarray

    def winding_numbers(self, queries: np.ndarray) -> np.ndarray:
        """``(Q,)`` generalised winding number of this surface at ``queries`` ``(Q, 3)`` (canonical)."""
        import igl

        if not len(queries):
            return np.zeros(0)
        q = np.ascontiguousarray(queries, np.float64)
        if len(self.faces) <= EXACT_WINDING_FACES:  # exact is cheaper than the tree for a box
            return igl.winding_number(self.vertices, self.faces, q)
        return igl.fast_winding_number(self.vertices, self.faces, q)

    def inside(self, queries: np.ndarray) -> np.ndarray:
        """``(Q,)`` bool: strictly inside the surface (``|w| > 0.5``)."""
        return np.abs(self.winding_numbers(queries)) > 0.5

    def distances(self, queries: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Unsigned distance ``(Q,)`` of ``(Q, 3)`` points to the surface, and the nearest face ``(Q,)``."""
        import igl

        if not len(queries):
            return np.zeros(0), np.zeros(0, dtype=np.int64)
        d2, face, _ = igl.point_mesh_squared_distance(
            np.ascontiguousarray(queries, np.float64), self.vertices, self.faces
        )
        return np.sqrt(np.maximum(d2, 0.0)), np.asarray(face, dtype=np.int64)

    def face_normals(self) -> np.ndarray:
        """``(F, 3)`` unit outward face normals (computed once)."""
        cached = self.__dict__.get("_face_normals")
        if cached is None:
            cached = self.__dict__["_face_normals"] = _unit_normals(self.vertices, self.faces)
        return cached


def mesh_key(vertices: np.ndarray, faces: np.ndarray) -> str:
    """Content hash of a mesh (vertex and face bytes)."""
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    h = hashlib.blake2b(digest_size=16)
    h.update(np.array(v.shape + f.shape, dtype=np.int64).tobytes())
    h.update(v.tobytes())
    h.update(f.tobytes())
    return h.hexdigest()


def repair_mesh(vertices: np.ndarray, faces: np.ndarray) -> trimesh.Trimesh:
    """The mesh with coincident vertices merged, duplicate and degenerate faces dropped, and every
    shell wound consistently outwards. The geometry (the set of surface points) is unchanged."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    diag = float(np.linalg.norm(v.max(axis=0) - v.min(axis=0))) or 1.0
    quantum = MERGE_TOLERANCE * diag
    _, first, inverse = np.unique(np.round(v / quantum), axis=0, return_index=True, return_inverse=True)
    f = inverse.reshape(-1)[f]
    v = v[first]
    f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])]
    _, keep = np.unique(np.sort(f, axis=1), axis=0, return_index=True)  # one face per vertex triple
    f = f[np.sort(keep)]
    mesh = trimesh.Trimesh(v, f, process=False)
    areas = mesh.area_faces
    mesh.update_faces(areas > 1e-14 * diag * diag)
    mesh.remove_unreferenced_vertices()
    trimesh.repair.fix_winding(mesh)
    if mesh.is_watertight:
        trimesh.repair.fix_inversion(mesh, multibody=True)
    else:
        _orient_open_shells(mesh)
    return mesh


def _orient_open_shells(mesh: trimesh.Trimesh) -> None:
    """Flip each open shell whose faces mostly point inwards (seen from the shell's centre)."""
    labels = trimesh.graph.connected_component_labels(mesh.face_adjacency, node_count=len(mesh.faces))
    centres = mesh.triangles_center
    normals = mesh.face_normals
    areas = mesh.area_faces
    faces = mesh.faces.copy()
    flipped = False
    for label in np.unique(labels):
        sel = labels == label
        centre = np.average(centres[sel], axis=0, weights=areas[sel] + 1e-30)
        outward = np.sum(areas[sel] * np.einsum("ij,ij->i", normals[sel], centres[sel] - centre))
        if outward < 0.0:
            faces[sel] = faces[sel][:, ::-1]
            flipped = True
    if flipped:
        mesh.faces = faces


def _unit_normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)


def _samples(mesh: trimesh.Trimesh, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    v, f = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    face_area = mesh.area_faces
    total = float(face_area.sum())
    normals = _unit_normals(v, f)
    count = int(np.clip(total / SAMPLE_SPACING**2, MIN_SAMPLES, MAX_SAMPLES))
    face = rng.choice(len(f), size=count, p=face_area / total)
    r1, r2 = rng.random(count), rng.random(count)
    s = np.sqrt(r1)
    tri = v[f[face]]
    pts = (1 - s)[:, None] * tri[:, 0] + (s * (1 - r2))[:, None] * tri[:, 1] + (s * r2)[:, None] * tri[:, 2]
    # Vertices carry no area of their own; their normal is the area-weighted mean of their faces'.
    vnormals = np.zeros_like(v)
    np.add.at(vnormals, f.reshape(-1), np.repeat(normals * face_area[:, None], 3, axis=0))
    vnormals /= np.maximum(np.linalg.norm(vnormals, axis=1, keepdims=True), 1e-30)
    points = np.concatenate([v, pts])
    areas = np.r_[np.zeros(len(v)), np.full(count, total / count)]
    return points, np.concatenate([vnormals, normals[face]]), areas


def _open_volume(
    lo: np.ndarray, hi: np.ndarray, wn, rng: np.random.Generator
) -> tuple[float, np.ndarray | None]:
    """Volume and centroid enclosed by an open surface, from a stratified sample of its box."""
    k = 16
    cells = np.stack(np.meshgrid(*[np.arange(k)] * 3, indexing="ij"), axis=-1).reshape(-1, 3)
    pts = lo + (cells + rng.random(cells.shape)) / k * (hi - lo)
    inside = np.abs(wn(pts)) > 0.5
    if not inside.any():
        return 0.0, None
    return float(np.prod(hi - lo) * inside.mean()), pts[inside].mean(axis=0)


_MEMO: OrderedDict[str, PartSurface] = OrderedDict()
_MEMO_PID = os.getpid()


def _nbytes(s: PartSurface) -> int:
    return sum(a.nbytes for a in (s.vertices, s.faces, s.points, s.normals, s.areas))


def part_surface(vertices: np.ndarray, faces: np.ndarray) -> PartSurface:
    """The (memoised) :class:`PartSurface` of a part mesh ``(V (n, 3), F (m, 3))`` (canonical frame)."""
    global _MEMO_PID
    if _MEMO_PID != os.getpid():
        _MEMO.clear()
        _MEMO_PID = os.getpid()
    key = mesh_key(vertices, faces)
    surface = _MEMO.get(key)
    if surface is not None:
        _MEMO.move_to_end(key)
        return surface
    mesh = repair_mesh(vertices, faces)
    rng = np.random.default_rng(int(key[:8], 16))
    points, normals, areas = _samples(mesh, rng)
    v = np.asarray(mesh.vertices, dtype=np.float64)
    f = np.asarray(mesh.faces, dtype=np.int64)
    closed = bool(mesh.is_watertight and mesh.is_winding_consistent)
    lo, hi = v.min(axis=0), v.max(axis=0)
    area = float(areas.sum())
    surface = PartSurface(key, v, f, closed, 0.0, lo, area, points, normals, areas, lo, hi)
    if closed:
        volume, com = abs(float(mesh.volume)), np.asarray(mesh.center_mass, dtype=np.float64)
    else:
        volume, com = _open_volume(lo, hi, surface.winding_numbers, rng)
    if not volume > 0.0 or com is None:  # encloses nothing: a thin slab of its area
        volume, com = area * 1e-3, np.average(points, axis=0, weights=areas)
    surface = PartSurface(key, v, f, closed, volume, com, area, points, normals, areas, lo, hi)
    _MEMO[key] = surface
    held = sum(_nbytes(s) for s in _MEMO.values())
    while held > _MEMO_BYTES and len(_MEMO) > 1:
        held -= _nbytes(_MEMO.popitem(last=False)[1])
    return surface
