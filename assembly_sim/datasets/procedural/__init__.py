"""Procedural furniture: the project's built-in dataset, parts as real products come.

Chairs, tables, storage furniture, benches and desks are built by 10 or 11 structurally
different templates per category with randomised dimensions and part counts, from closed
primitives (:mod:`assembly_sim.geometry.primitives`) and concave closed solids
(:mod:`assembly_sim.geometry.solids`, :mod:`~assembly_sim.datasets.procedural.shapes`): side
frames of legs and rails in one piece, slatted boards, slab ends with arches and windows, bent
tubes, shells, open drawer boxes, turned legs. Ground truth is physically sensible by
construction: joints are flush face-to-face contacts (gap 0), parts never overlap, the whole is
connected and stands on the floor with its centre of mass over the parts that touch it.
Equivalent parts (legs, slats, doors) are one canonical mesh placed several times.

Templates live in one module per kind: ``chairs`` (legged chairs), ``chairs_bases`` (sled,
swivel, lounge), ``chairs_frames`` (side frames, shells, cantilevers, stools), ``tables`` and
``tables_more``, ``storage`` and ``storage_more``, ``benches`` and ``benches_more``, ``desks``
and ``desks_more``.

>>> asm = generate("chair", 42)            # doctest: +SKIP
>>> asm.id, asm.metadata["template"]        # doctest: +SKIP
('chair_000042', 'four_leg')

Everything is deterministic for a given ``(category, seed, max_parts, template)``.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from assembly_sim.assembly import GENERATED_SOURCE, MAX_PARTS, Assembly, build_assembly
from assembly_sim.datasets.procedural import (
    benches,
    benches_more,
    chairs,
    chairs_bases,
    chairs_frames,
    desks,
    desks_more,
    storage,
    storage_more,
    tables,
    tables_more,
)
from assembly_sim.datasets.procedural.builder import Design, Template, design_problem

__all__ = ["CATEGORIES", "TEMPLATES", "Design", "choose_template", "design", "generate"]

CATEGORIES: tuple[str, ...] = ("chair", "table", "storage", "bench", "desk")
_REGISTRY: dict[str, dict[str, Template]] = {
    "chair": {**chairs.TEMPLATES, **chairs_bases.TEMPLATES, **chairs_frames.TEMPLATES},
    "table": {**tables.TEMPLATES, **tables_more.TEMPLATES},
    "storage": {**storage.TEMPLATES, **storage_more.TEMPLATES},
    "bench": {**benches.TEMPLATES, **benches_more.TEMPLATES},
    "desk": {**desks.TEMPLATES, **desks_more.TEMPLATES},
}
TEMPLATES: dict[str, tuple[str, ...]] = {c: tuple(_REGISTRY[c]) for c in CATEGORIES}
# Redraws of a template's dimensions when a draw would create accidental groups or thin parts.
MAX_ATTEMPTS = 40


def choose_template(category: str, seed: int, max_parts: int = MAX_PARTS) -> str:
    """The template :func:`generate` uses for ``seed`` (cheap: no geometry is built).

    It is drawn from the seed among the category's templates that can be reduced to ``max_parts``,
    balanced: each block of consecutive seeds ``[n*k, n*(k+1))`` (n templates) uses every
    template once, in an order shuffled by the block.
    """
    _check(category, seed, max_parts)
    fitting = [name for name, t in _REGISTRY[category].items() if t.min_parts <= max_parts]
    if not fitting:
        smallest = min(t.min_parts for t in _REGISTRY[category].values())
        raise ValueError(
            f"max_parts={max_parts} is below the smallest {category} template ({smallest} parts)"
        )
    n = len(fitting)
    perm = np.random.default_rng([CATEGORIES.index(category), seed // n]).permutation(n)
    return fitting[int(perm[seed % n])]


def design(category: str, seed: int, max_parts: int = MAX_PARTS, template: str | None = None) -> Design:
    """The furniture for ``seed`` as world-frame meshes (metres), before the dataset conventions.

    Raises:
        ValueError: unknown category or template, a bad seed, or ``max_parts`` too small.
    """
    _check(category, seed, max_parts)
    if template is None:
        template = choose_template(category, seed, max_parts)
    templates = _REGISTRY[category]
    if template not in templates:
        raise ValueError(f"unknown {category} template {template!r}; valid: {', '.join(templates)}")
    spec = templates[template]
    if spec.min_parts > max_parts:
        raise ValueError(
            f"template {template!r} needs at least {spec.min_parts} parts, max_parts={max_parts}"
        )
    t_index = list(templates).index(template)
    problem = None
    for attempt in range(MAX_ATTEMPTS):
        rng = np.random.default_rng([CATEGORIES.index(category), seed, t_index, attempt])
        d = spec.build(rng, max_parts).design(category, template, seed)
        problem = design_problem(d)
        if problem is None:
            return d
    warnings.warn(
        f"{category} {template} seed {seed}: kept a design with a problem ({problem}) "
        f"after {MAX_ATTEMPTS} draws",
        stacklevel=2,
    )
    return d


def generate(category: str, seed: int, max_parts: int = MAX_PARTS, template: str | None = None) -> Assembly:
    """One procedural furniture as an :class:`~assembly_sim.assembly.Assembly`.

    Args:
        category: one of :data:`CATEGORIES`.
        seed: non-negative integer; the same seed gives identical arrays.
        max_parts: upper bound on the part count (templates drop optional parts to fit).
        template: one of ``TEMPLATES[category]``; drawn from the seed when None.
    Returns:
        The assembly, id ``"<category>_<seed:06d>"`` (with ``"_<template>"`` appended when an
        explicitly requested template differs from the one the seed would choose), and metadata
        ``{"template", "seed", "source": "procedural", "connections": [[i, j], ...], "params"}``
        where ``connections`` are the designed face-to-face joints.
    """
    d = design(category, seed, max_parts, template)
    assembly_id = f"{category}_{seed:06d}"
    if template is not None and template != choose_template(category, seed, max_parts):
        assembly_id += f"_{template}"
    metadata: dict[str, Any] = {
        "template": d.template,
        "seed": seed,
        "source": GENERATED_SOURCE,
        "connections": [list(j) for j in d.joints],
        "params": d.params,
    }
    return build_assembly(
        assembly_id,
        category,
        d.meshes,
        labels=d.labels,
        seed=seed,
        metadata=metadata,
        max_parts=max_parts,
        share_geometry=d.share,
    )


def _check(category: str, seed: int, max_parts: int) -> None:
    if category not in _REGISTRY:
        raise ValueError(f"unknown category {category!r}; valid categories: {', '.join(CATEGORIES)}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    if (
        isinstance(max_parts, bool)
        or not isinstance(max_parts, int | np.integer)
        or not 1 <= max_parts <= MAX_PARTS
    ):
        raise ValueError(f"max_parts must be an integer in [1, {MAX_PARTS}], got {max_parts!r}")
