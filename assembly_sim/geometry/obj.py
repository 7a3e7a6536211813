"""Minimal Wavefront OBJ reading and writing (vertices and triangular faces only).

Our own reader is strict and fast: it keeps vertex order (trimesh merges vertices), triangulates
polygons as fans, and reports malformed files as ``ValueError`` with the line number.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from assembly_sim import atomic_io


def obj_text(
    vertices: np.ndarray, faces: np.ndarray, groups: list[tuple[str, int, int]] | None = None
) -> str:
    """OBJ text for a mesh; ``groups`` names ``(name, first, end)`` face ranges as ``o`` objects."""
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in np.asarray(vertices, dtype=np.float64)]
    faces = np.asarray(faces, dtype=np.int64) + 1
    if groups is None:
        groups = [("", 0, len(faces))]
    for name, start, end in groups:
        if name:
            lines.append(f"o {name}")
        lines.extend(f"f {a} {b} {c}" for a, b, c in faces[start:end])
    return "\n".join(lines) + "\n"


def write_obj(path: str | Path, vertices: np.ndarray, faces: np.ndarray) -> Path:
    """Atomically write a triangle mesh as OBJ."""
    return atomic_io.write_text(path, obj_text(vertices, faces))


def read_obj(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read vertices ``(V, 3)`` and triangles ``(F, 3)`` from an OBJ file (all objects merged)."""
    verts: list[list[float]] = []
    faces: list[list[int]] = []
    with open(path, encoding="utf-8", errors="replace") as f:
        for lineno, line in enumerate(f, 1):
            if line.startswith("v "):
                parts = line.split()
                if len(parts) < 4:
                    raise ValueError(f"line {lineno}: vertex needs 3 coordinates")
                try:
                    verts.append([float(parts[1]), float(parts[2]), float(parts[3])])
                except ValueError:
                    raise ValueError(f"line {lineno}: bad vertex coordinates") from None
            elif line.startswith("f "):
                try:
                    idx = [int(tok.split("/")[0]) for tok in line.split()[1:]]
                except ValueError:
                    raise ValueError(f"line {lineno}: bad face indices") from None
                if len(idx) < 3:
                    raise ValueError(f"line {lineno}: face needs at least 3 vertices")
                # OBJ indices are 1-based; negative ones count back from the last vertex so far.
                idx = [i - 1 if i > 0 else len(verts) + i for i in idx]
                faces.extend([idx[0], idx[k], idx[k + 1]] for k in range(1, len(idx) - 1))
    v = np.asarray(verts, dtype=np.float64).reshape(-1, 3)
    fa = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if len(fa) and (fa.min() < 0 or fa.max() >= len(v)):
        raise ValueError("face index out of range")
    return v, fa
