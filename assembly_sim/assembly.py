"""The data model: :class:`Part` and :class:`Assembly`.

A part is stored in its canonical frame (centred, PCA axes, the shape's scale); its ground-truth
pose places it into the assembled shape (see :mod:`assembly_sim.pose` for the pose convention).
Every dataset loader ends in :func:`build_assembly`, which applies the conventions once.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from assembly_sim import pose as P
from assembly_sim.camera import view_camera
from assembly_sim.geometry import sampling

MAX_PARTS = 20
# The metadata ``source`` of the generator's assemblies, whose parts touch (:attr:`Assembly.parts_touch`).
GENERATED_SOURCE = "procedural"


@dataclass
class Part:
    """One rigid part in its canonical frame.

    Attributes:
        vertices: ``(V, 3)`` float64 mesh vertices.
        faces: ``(F, 3)`` int64 triangle indices.
        points: ``(P, 3)`` float32 surface points (P = 1000 by default).
        label: semantic label, e.g. ``"leg"``.
    """

    vertices: np.ndarray
    faces: np.ndarray
    points: np.ndarray
    label: str = ""

    @property
    def aabb_diagonal(self) -> float:
        """Diagonal of the canonical-frame axis-aligned bounding box."""
        return float(np.linalg.norm(self.vertices.max(axis=0) - self.vertices.min(axis=0)))


@dataclass
class Assembly:
    """A furniture: parts, their ground-truth poses, equivalence groups and assembly order.

    Attributes:
        id: unique id within its dataset.
        category: ``"chair"``, ``"table"``, ``"storage"`` or a dataset's own category name.
        parts: the N parts.
        poses: ``(N, 7)`` ground-truth poses ``[tx, ty, tz, qw, qx, qy, qz]``.
        groups: equivalence groups (lists of part indices, covering every part once).
        order: ground-truth placement sequence (``order[0]`` is placed first).
        metadata: free-form JSON-serialisable information (template, source, connections, ...).
    """

    id: str
    category: str
    parts: list[Part]
    poses: np.ndarray
    groups: list[list[int]]
    order: list[int]
    metadata: dict[str, Any] = field(default_factory=dict)

    @property
    def n_parts(self) -> int:
        """Number of parts N."""
        return len(self.parts)

    @property
    def parts_touch(self) -> bool:
        """Whether its parts are modelled touching at their joints, reaching nowhere into each
        other: the generator's furniture (metadata ``source`` ``"procedural"``). Other sources'
        meshes may overlap at a joint (a dowel in its hole), as real products' do."""
        return self.metadata.get("source") == GENERATED_SOURCE

    @property
    def group_ids(self) -> np.ndarray:
        """``(N,)`` index of each part's equivalence group."""
        ids = np.empty(self.n_parts, dtype=np.int64)
        for g, members in enumerate(self.groups):
            ids[members] = g
        return ids

    @property
    def steps(self) -> np.ndarray:
        """``(N,)`` step of each part: its position in :attr:`order`."""
        steps = np.empty(self.n_parts, dtype=np.int64)
        steps[np.asarray(self.order)] = np.arange(self.n_parts)
        return steps

    def canonical_points(self) -> np.ndarray:
        """``(N, P, 3)`` canonical point clouds stacked."""
        return np.stack([p.points for p in self.parts])

    def world_points(self, poses: np.ndarray | None = None) -> np.ndarray:
        """``(N, P, 3)`` point clouds posed by ``poses`` (default: ground truth)."""
        poses = self.poses if poses is None else poses
        return P.apply_pose(poses, self.canonical_points())

    def world_vertices(self, i: int, poses: np.ndarray | None = None) -> np.ndarray:
        """``(V, 3)`` vertices of part ``i`` posed by ``poses`` (default: ground truth)."""
        poses = self.poses if poses is None else poses
        return P.apply_pose(poses[i], self.parts[i].vertices)

    def world_mesh(self, poses: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The whole posed shape as one mesh: ``(vertices, faces, part_index_per_face)``."""
        verts, faces, owner, base = [], [], [], 0
        for i, part in enumerate(self.parts):
            verts.append(self.world_vertices(i, poses))
            faces.append(part.faces + base)
            owner.append(np.full(len(part.faces), i))
            base += len(part.vertices)
        return np.concatenate(verts), np.concatenate(faces), np.concatenate(owner)

    def validate(self) -> None:
        """Raise ``ValueError`` describing the first inconsistency found."""
        n = self.n_parts
        if n == 0:
            raise ValueError("assembly has no parts")
        if self.poses.shape != (n, 7):
            raise ValueError(f"poses have shape {self.poses.shape}, expected ({n}, 7)")
        problem = P.validate_poses(self.poses, n)
        if problem:
            raise ValueError(problem)
        if sorted(self.order) != list(range(n)):
            raise ValueError("order is not a permutation of the part indices")
        if sorted(i for g in self.groups for i in g) != list(range(n)):
            raise ValueError("groups do not cover every part exactly once")
        for i, part in enumerate(self.parts):
            validate_mesh(part.vertices, part.faces, f"part {i}")
            if part.points.ndim != 2 or part.points.shape[1] != 3 or not np.all(np.isfinite(part.points)):
                raise ValueError(f"part {i}: points must be a finite (P, 3) array")


def validate_mesh(vertices: np.ndarray, faces: np.ndarray, what: str = "mesh") -> None:
    """Raise ``ValueError`` if a mesh has no faces, non-finite vertices or out-of-range indices."""
    if vertices.ndim != 2 or vertices.shape[1] != 3 or len(vertices) == 0:
        raise ValueError(f"{what}: vertices must be a non-empty (V, 3) array")
    if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
        raise ValueError(f"{what}: mesh has no faces")
    if not np.all(np.isfinite(vertices)):
        raise ValueError(f"{what}: vertices contain NaN or infinite values")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise ValueError(f"{what}: face indices out of range")


def build_assembly(
    assembly_id: str,
    category: str,
    world_meshes: list[tuple[np.ndarray, np.ndarray]],
    labels: list[str] | None = None,
    seed: int = 0,
    metadata: dict[str, Any] | None = None,
    n_points: int = sampling.N_POINTS,
    max_parts: int = MAX_PARTS,
    share_geometry: list[int] | None = None,
    points: list[np.ndarray] | None = None,
    groups: list[list[int]] | None = None,
    order: list[int] | None = None,
) -> Assembly:
    """Apply the project's conventions to parts given as meshes in an assembled (Z-up) frame.

    Normalises the whole shape (AABB diagonal 1, on z = 0, centred in x, y), puts each part in
    its PCA canonical frame, samples its points (10000 surface samples, FPS to ``n_points``),
    groups equivalent parts and derives the ground-truth order from view 0.

    Args:
        world_meshes: per part ``(vertices (V, 3), faces (F, 3))`` in the assembled frame.
        labels: per part semantic label.
        seed: seeds the point sampling (results are deterministic for a given seed).
        share_geometry: optional per part index of a part with identical geometry; such parts
            reuse that part's canonical mesh and points (legs, slats), which is both faster and
            makes equivalent parts exactly equal.
        points: optional per part ``(P, 3)`` surface points in the same assembled frame (a
            dataset's own sampling); when given they are used instead of sampling.
        groups, order: optional equivalence groups and placement order from the source dataset;
            when omitted they are derived by the AABB-diagonal rule and the paper's order rule.
    """
    n = len(world_meshes)
    if n == 0:
        raise ValueError("assembly has no parts")
    if n > max_parts:
        raise ValueError(f"{n} parts exceed the maximum of {max_parts}")
    for i, (v, f) in enumerate(world_meshes):
        validate_mesh(np.asarray(v, dtype=np.float64), np.asarray(f), f"part {i}")
    labels = labels or [""] * n
    scale, offset = sampling.normalisation_transform(np.concatenate([v for v, _ in world_meshes]))
    rng = np.random.default_rng(seed)
    parts: list[Part] = []
    poses = np.zeros((n, 7))
    for i, (v, f) in enumerate(world_meshes):
        v = np.asarray(v, dtype=np.float64) * scale + offset
        f = np.asarray(f, dtype=np.int64)
        src = share_geometry[i] if share_geometry is not None else i
        if src < i:
            # Same geometry as an earlier part, rigidly moved: reuse its canonical mesh and points.
            ref = parts[src]
            v_src = np.asarray(world_meshes[src][0], dtype=np.float64) * scale + offset
            moved = _rigid_fit(v_src, v)
            poses[i] = P.matrix_to_pose(moved @ P.pose_to_matrix(poses[src]))
            parts.append(Part(ref.vertices, ref.faces, ref.points, labels[i]))
            continue
        if points is not None:
            dense = np.asarray(points[i], dtype=np.float64) * scale + offset
        else:
            dense = sampling.sample_surface(v, f, sampling.N_SURFACE_SAMPLES, rng)
        centre, rot = sampling.pca_frame(v, f, dense)
        canon_v = (v - centre) @ rot
        canon_dense = (dense - centre) @ rot
        if points is not None and len(canon_dense) <= n_points:
            pts = canon_dense.astype(np.float32)
        else:
            pts = canon_dense[sampling.farthest_point_sampling(canon_dense, n_points)].astype(np.float32)
        poses[i, :3] = centre
        poses[i, 3:] = P.matrix_to_quat(rot)
        parts.append(Part(canon_v, f, pts, labels[i]))
    if groups is None:
        groups = sampling.equivalence_groups(np.array([p.aabb_diagonal for p in parts]))
    if order is None:
        lo, hi = _bounds(parts, poses)
        order = sampling.ground_truth_order(poses[:, :3], groups, view_camera(0, lo, hi).eye)
    asm = Assembly(assembly_id, category, parts, poses, groups, order, dict(metadata or {}))
    asm.validate()
    return asm


def _bounds(parts: list[Part], poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    pts = np.concatenate([P.apply_pose(poses[i], p.vertices) for i, p in enumerate(parts)])
    return pts.min(axis=0), pts.max(axis=0)


def _rigid_fit(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """4x4 rigid transform mapping corresponding points ``src`` onto ``dst`` (Kabsch)."""
    cs, cd = src.mean(axis=0), dst.mean(axis=0)
    u, _, vt = np.linalg.svd((src - cs).T @ (dst - cd))
    d = np.sign(np.linalg.det(vt.T @ u.T))
    rot = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    out = np.eye(4)
    out[:3, :3] = rot
    out[:3, 3] = cd - rot @ cs
    return out
