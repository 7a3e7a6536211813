"""Shared machinery of the furniture templates: collecting parts, joints and shared geometry.

A template places closed primitives (:mod:`assembly_sim.geometry.primitives`) in an assembled,
Z-up, front-faces--Y frame in metres, declaring which parts join. Joints are designed face to
face and flush (gap exactly 0), parts that do not join keep a clear gap. The :class:`Builder`
gathers them; :func:`design_problem` checks a finished design against what the dataset
conventions will do to it (grouping by canonical AABB diagonal, thin parts) so the generator can
redraw its dimensions instead of producing accidental groups.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from assembly_sim.geometry import sampling
from assembly_sim.geometry.primitives import Mesh

# Smallest part extent after normalisation that physics handles well.
MIN_THICKNESS = 0.01
# Templates size thin parts with this fraction of the shape's diagonal, leaving room above MIN_THICKNESS.
THICKNESS_FRACTION = 0.0125
# Different geometries whose canonical diagonals come closer than this would be grouped together
# (the grouping tolerance is sampling.GROUP_TOLERANCE); keep a margin above it.
GROUP_MARGIN = 1.6 * sampling.GROUP_TOLERANCE


class DoesNotFit(ValueError):
    """A template cannot be built within the requested ``max_parts``."""


@dataclass
class Design:
    """A furniture before the dataset conventions are applied.

    Attributes:
        category: one of :data:`~assembly_sim.datasets.procedural.CATEGORIES`.
        template: template name.
        seed: the generator seed.
        meshes: per part world-frame ``(vertices (V, 3), faces (F, 3))`` in metres.
        labels: per part semantic label.
        share: per part index of the first part with identical geometry (itself if none earlier).
        joints: designed contacts ``(i, j)``, ``i < j``.
        params: the template's sampled parameters (JSON-serialisable).
    """

    category: str
    template: str
    seed: int
    meshes: list[tuple[np.ndarray, np.ndarray]]
    labels: list[str]
    share: list[int]
    joints: list[tuple[int, int]]
    params: dict[str, Any] = field(default_factory=dict)

    @property
    def n_parts(self) -> int:
        """Number of parts."""
        return len(self.meshes)


class Builder:
    """Collects the parts of one furniture.

    Identical local shapes (same vertex and face arrays) are recognised and recorded as shared
    geometry, so a template only has to build a leg once and place it four times.
    """

    def __init__(self) -> None:
        self.meshes: list[Mesh] = []
        self.labels: list[str] = []
        self.share: list[int] = []
        self.joints: set[tuple[int, int]] = set()
        self.params: dict[str, Any] = {}
        self._first_with: dict[bytes, int] = {}

    def __len__(self) -> int:
        return len(self.meshes)

    def add(
        self,
        shape: Mesh,
        label: str,
        at: Sequence[float] = (0.0, 0.0, 0.0),
        rotation: np.ndarray | None = None,
        joins: Iterable[int] = (),
    ) -> int:
        """Place ``shape`` (rotated by ``rotation`` ``(3, 3)``, then moved by ``at``) and return its index.

        ``joins`` lists earlier parts this one is designed to touch face to face.
        """
        idx = len(self.meshes)
        key = shape.vertices.tobytes() + b"|" + shape.faces.tobytes()
        self.share.append(self._first_with.setdefault(key, idx))
        self.meshes.append(shape.transformed(rotation, at))
        self.labels.append(label)
        for j in joins:
            self.join(idx, j)
        return idx

    def join(self, i: int, j: int) -> None:
        """Record that parts ``i`` and ``j`` touch."""
        if i == j or not (0 <= i < len(self.meshes) and 0 <= j < len(self.meshes)):
            raise ValueError(f"bad joint ({i}, {j}) with {len(self.meshes)} parts")
        self.joints.add((min(i, j), max(i, j)))

    def join_flush(self, i: int, others: Iterable[int], tol: float = 1e-9) -> None:
        """Join ``i`` with each of ``others`` whose bounding box meets its box face to face.

        Exact for axis-aligned boxes (planks on aprons); other shapes declare joints explicitly.
        """
        a = self.meshes[i].bounds
        for j in others:
            bb = self.meshes[j].bounds
            overlap = np.minimum(a[1], bb[1]) - np.maximum(a[0], bb[0])
            touching = np.abs(overlap) <= tol
            if touching.sum() == 1 and np.all(overlap[~touching] > tol):
                self.join(i, j)

    def design(self, category: str, template: str, seed: int) -> Design:
        """Freeze the collected parts into a :class:`Design`."""
        return Design(
            category,
            template,
            seed,
            [m.as_tuple() for m in self.meshes],
            list(self.labels),
            list(self.share),
            sorted(self.joints),
            _jsonable(self.params),
        )


class Template(NamedTuple):
    """A template: its builder function and the fewest parts it can be reduced to."""

    build: Callable[[np.random.Generator, int], Builder]
    min_parts: int


def fit_budget(
    base: int, counts: dict[str, int], reductions: Sequence[tuple[str, int]], max_parts: int
) -> dict[str, int]:
    """Reduce optional part counts until ``base + sum(counts) <= max_parts``.

    Args:
        base: parts every variant has.
        counts: optional feature name -> part count it adds.
        reductions: ``(feature, value)`` steps applied in order (each caps that feature's count
            at ``value``) until the total fits.
    Raises:
        DoesNotFit: when even the fully reduced design has more than ``max_parts`` parts.
    """
    counts = dict(counts)
    for name, value in reductions:
        if base + sum(counts.values()) <= max_parts:
            break
        counts[name] = min(counts[name], value)
    total = base + sum(counts.values())
    if total > max_parts:
        raise DoesNotFit(f"needs {total} parts, more than max_parts={max_parts}")
    return counts


def min_thickness(*extents: float) -> float:
    """Thinnest dimension a part may have for a shape of overall extents (metres)."""
    return THICKNESS_FRACTION * float(np.linalg.norm(extents))


def canonical_extents(design: Design) -> dict[int, np.ndarray]:
    """Per geometry (first part index) the ``(3,)`` canonical AABB extents after normalisation.

    Computed exactly as :func:`assembly_sim.assembly.build_assembly` derives a part's canonical
    frame (normalise, exact surface PCA), so the diagonals are the ones it groups by; the PCA
    axis signs do not change the extents.
    """
    scale, offset = sampling.normalisation_transform(np.concatenate([v for v, _ in design.meshes]))
    out = {}
    for i, (v, f) in enumerate(design.meshes):
        if design.share[i] != i:
            continue
        v = np.asarray(v, dtype=np.float64) * scale + offset
        centre, cov = sampling.surface_moments(v, f)
        _, vecs = np.linalg.eigh(cov)
        canon = (v - centre) @ vecs[:, ::-1]
        out[i] = canon.max(axis=0) - canon.min(axis=0)
    return out


def design_problem(design: Design) -> str | None:
    """Why ``design`` would not come out as intended, or None.

    Problems: two different geometries whose canonical diagonals would put them in one
    equivalence group, or a part thinner than :data:`MIN_THICKNESS` after normalisation.
    """
    extents = canonical_extents(design)
    firsts = sorted(extents, key=lambda i: float(np.linalg.norm(extents[i])))
    diags = [float(np.linalg.norm(extents[i])) for i in firsts]
    for k in range(1, len(firsts)):
        if diags[k] - diags[k - 1] <= GROUP_MARGIN:
            a, b = firsts[k - 1], firsts[k]
            return f"{design.labels[a]} and {design.labels[b]} have near-equal diagonals"
    for i, e in extents.items():
        if e.min() < MIN_THICKNESS:
            return f"{design.labels[i]} is {e.min():.4f} thin"
    return None


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float):
        return round(value, 6)
    return value
