"""Point sampling and the canonical conventions every dataset goes through.

- :func:`sample_surface`: area-weighted uniform surface samples (10000 per part by default).
- :func:`farthest_point_sampling`: FPS down to 1000 points, as in the paper.
- :func:`pca_frame`: a part's canonical frame (centred, axes from PCA of its surface points).
- :func:`normalisation_transform`: scale/translation that gives the assembled shape an AABB
  diagonal of 1, resting on z = 0, centred in x and y.
- :func:`equivalence_groups`: parts with the same canonical AABB diagonal form a group.
- :func:`ground_truth_order`: the paper's order rule (groups bottom to top, farthest from camera first).
"""

from __future__ import annotations

import fpsample
import numpy as np

N_SURFACE_SAMPLES = 10_000
N_POINTS = 1000
GROUP_TOLERANCE = 1e-3


def mesh_area(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Total surface area of a triangle mesh ``(V, 3)``, ``(F, 3)``."""
    tri = vertices[faces]
    return float(0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum())


def sample_surface(
    vertices: np.ndarray, faces: np.ndarray, count: int, rng: np.random.Generator
) -> np.ndarray:
    """``count`` points uniformly distributed over the mesh surface (area-weighted): ``(count, 3)``."""
    tri = np.asarray(vertices, dtype=np.float64)[np.asarray(faces)]
    areas = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    total = areas.sum()
    if not np.isfinite(total) or total <= 0:
        raise ValueError("mesh has zero surface area")
    face = rng.choice(len(faces), size=count, p=areas / total)
    r1, r2 = rng.random((2, count))
    flip = r1 + r2 > 1.0
    r1[flip], r2[flip] = 1.0 - r1[flip], 1.0 - r2[flip]
    t = tri[face]
    return t[:, 0] + r1[:, None] * (t[:, 1] - t[:, 0]) + r2[:, None] * (t[:, 2] - t[:, 0])


def farthest_point_sampling(points: np.ndarray, count: int, start: int = 0) -> np.ndarray:
    """Indices of ``count`` points chosen by farthest point sampling, starting at index ``start``.

    Uses fpsample's bucket/KD-line implementation (about 3 ms for 10000 -> 1000 points).
    """
    points = np.ascontiguousarray(points, dtype=np.float32)
    if count >= len(points):
        return np.arange(len(points))
    return np.asarray(
        fpsample.bucket_fps_kdline_sampling(points, count, h=5, start_idx=start), dtype=np.int64
    )


def sample_part_points(
    vertices: np.ndarray,
    faces: np.ndarray,
    rng: np.random.Generator,
    n_points: int = N_POINTS,
    n_surface: int = N_SURFACE_SAMPLES,
) -> np.ndarray:
    """The paper's per-part point cloud: ``n_surface`` surface samples, then FPS to ``n_points``."""
    dense = sample_surface(vertices, faces, n_surface, rng)
    return dense[farthest_point_sampling(dense, n_points)]


def surface_moments(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact area-weighted centroid ``(3,)`` and covariance ``(3, 3)`` of a mesh surface."""
    tri = np.asarray(vertices, dtype=np.float64)[np.asarray(faces)]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    total = area.sum()
    if not np.isfinite(total) or total <= 0:
        raise ValueError("mesh has zero surface area")
    s = tri.sum(axis=1)
    centroid = (area[:, None] * s).sum(axis=0) / (3.0 * total)
    # Integral of x x^T over a triangle: A/12 * (sum_k v_k v_k^T + s s^T).
    second = np.einsum("f,fki,fkj->ij", area, tri, tri) + np.einsum("f,fi,fj->ij", area, s, s)
    cov = second / (12.0 * total) - np.outer(centroid, centroid)
    return centroid, cov


def pca_frame(
    vertices: np.ndarray, faces: np.ndarray, points: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Canonical frame of a part: its surface centroid and principal axes.

    Returns ``(centre (3,), rotation (3, 3))`` whose columns are the principal axes of the exact
    surface covariance in decreasing variance, forming a right-handed frame:
    ``p_canonical = rotation.T @ (p - centre)``. Each axis points towards the side with the larger
    third moment of ``points`` (surface samples), or, for a symmetric part, towards the positive
    world axis it is closest to.
    """
    centre, cov = surface_moments(vertices, faces)
    _, vecs = np.linalg.eigh(cov)
    rot = vecs[:, ::-1].copy()
    x = (points if points is not None else vertices) - centre
    for k in range(3):
        proj = x @ rot[:, k]
        skew = np.mean(proj**3)
        scale = np.mean(np.abs(proj) ** 3) + 1e-12
        if abs(skew) / scale > 0.05:
            sign = np.sign(skew)
        else:
            big = np.argmax(np.abs(rot[:, k]))
            sign = np.sign(rot[big, k]) or 1.0
        rot[:, k] *= sign
    if np.linalg.det(rot) < 0:
        rot[:, 2] *= -1
    return centre, rot


def normalisation_transform(vertices: np.ndarray) -> tuple[float, np.ndarray]:
    """``(scale, offset)`` with ``p_norm = scale * p + offset`` for the project's shape convention.

    After it the points' AABB has diagonal 1, its lowest point is at z = 0 and it is centred in x, y.
    """
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    diag = np.linalg.norm(hi - lo)
    if not np.isfinite(diag) or diag <= 0:
        raise ValueError("shape has a degenerate bounding box")
    scale = 1.0 / diag
    centre = 0.5 * (lo + hi)
    offset = -scale * np.array([centre[0], centre[1], lo[2]])
    return scale, offset


def equivalence_groups(diagonals: np.ndarray, tolerance: float = GROUP_TOLERANCE) -> list[list[int]]:
    """Group parts whose canonical AABB diagonals ``(N,)`` agree within ``tolerance``.

    Parts are sorted by diagonal and a new group starts wherever consecutive diagonals differ by
    more than ``tolerance``. Groups are returned sorted by their smallest part index, members
    ascending.
    """
    order = np.argsort(diagonals, kind="stable")
    groups: list[list[int]] = []
    prev = None
    for i in order:
        if prev is None or diagonals[i] - prev > tolerance:
            groups.append([])
        groups[-1].append(int(i))
        prev = diagonals[i]
    groups = [sorted(g) for g in groups]
    return sorted(groups, key=lambda g: g[0])


def ground_truth_order(centres: np.ndarray, groups: list[list[int]], camera_eye: np.ndarray) -> list[int]:
    """The paper's assembly order rule.

    Groups are ordered bottom to top by the mean z of their parts' centres; within a group the
    part farthest from the manual camera (view 0) comes first. Ties keep the lower index first.

    Args:
        centres: ``(N, 3)`` world-frame part centres (the translation of each ground-truth pose).
        groups: equivalence groups of part indices.
        camera_eye: ``(3,)`` position of the view-0 camera.
    """
    group_z = [float(np.mean(centres[g, 2])) for g in groups]
    order: list[int] = []
    for gi in sorted(range(len(groups)), key=lambda k: (round(group_z[k], 9), groups[k][0])):
        g = groups[gi]
        dist = np.linalg.norm(centres[g] - camera_eye, axis=1)
        order.extend(int(g[k]) for k in sorted(range(len(g)), key=lambda k: (-round(dist[k], 9), g[k])))
    return order
