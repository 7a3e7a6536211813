"""Shared test helpers: tolerant comparisons and tiny hand-built assemblies."""

from __future__ import annotations

import numpy as np
import trimesh

from assembly_sim import Assembly, build_assembly


def assert_close(actual, expected, rtol: float = 1e-5, atol: float = 1e-8, msg: str = "") -> None:
    """Assert arrays (numpy or torch) are elementwise close, reporting the worst offender."""
    a = np.asarray(actual.detach().cpu() if hasattr(actual, "detach") else actual, dtype=np.float64)
    e = np.asarray(expected.detach().cpu() if hasattr(expected, "detach") else expected, dtype=np.float64)
    assert a.shape == e.shape, f"{msg} shape {a.shape} != {e.shape}"
    err = np.abs(a - e) - (atol + rtol * np.abs(e))
    if np.any(err > 0):
        k = np.unravel_index(np.argmax(err), a.shape)
        raise AssertionError(
            f"{msg} not close at {k}: {a[k]} vs {e[k]} (max abs diff {np.abs(a - e).max():.3g})"
        )


def box_table(seed: int = 0, leg: str = "box") -> Assembly:
    """A 5-part table (top + 4 identical legs) whose legs touch the top exactly."""
    top = trimesh.creation.box((1.0, 0.6, 0.06))
    top.apply_translation((0, 0, 0.73))
    shape = trimesh.creation.box((0.06, 0.06, 0.7)) if leg == "box" else trimesh.creation.cylinder(0.03, 0.7)
    meshes = [(top.vertices, top.faces)]
    for x in (-0.44, 0.44):
        for y in (-0.24, 0.24):
            m = shape.copy()
            m.apply_translation((x, y, 0.35))
            meshes.append((m.vertices, m.faces))
    return build_assembly(
        "box_table",
        "table",
        meshes,
        ["top", "leg", "leg", "leg", "leg"],
        seed=seed,
        share_geometry=[0, 1, 1, 1, 1],
    )


def box_stack(n: int = 2, size: float = 0.2) -> Assembly:
    """``n`` equal cubes stacked exactly on top of each other."""
    meshes = []
    for k in range(n):
        m = trimesh.creation.box((size, size, size))
        m.apply_translation((0, 0, size * (k + 0.5)))
        meshes.append((m.vertices, m.faces))
    return build_assembly(f"stack{n}", "storage", meshes, ["box"] * n, share_geometry=[0] * n)


Box = tuple[tuple[float, float, float], tuple[float, float, float]]  # (extents, centre)


def boxes_assembly(name: str, category: str, parts: list[list[Box]], labels: list[str]) -> Assembly:
    """An assembly whose parts are axis-aligned boxes: each part a list of ``(extents, centre)``
    boxes, concatenated into one mesh (a frame of two legs and a rail is one part)."""
    meshes = []
    for boxes in parts:
        pieces = []
        for extents, centre in boxes:
            b = trimesh.creation.box(extents)
            b.apply_translation(centre)
            pieces.append(b)
        m = trimesh.util.concatenate(pieces)
        meshes.append((m.vertices, m.faces))
    return build_assembly(name, category, meshes, labels)
