"""Procedural furniture looks like real products: concave parts in every category, ground truth
the physics judge calls plausible, manuals whose every step shows its part, determinism.

Checked independently of how the generator builds the parts:

- concave: a part is *clearly concave* when its volume (trimesh) is at most ``CONCAVE`` of its
  convex hull's volume (a box, a cylinder or a tapered leg is 1.0; a side frame, a slatted
  board, an open drawer box or a bent tube is well below); at least a quarter of all parts are;
- plausible: ``Judge(PhysicsConfig(modes=("jointed",)))`` on the ground truth (no new
  interpenetration, connected, on the floor, in static equilibrium with joints by face-contact
  area under gravity and a service load);
- manuals: every step of the ground-truth manual adds visible lines on its own part only.

The geometry audit (closed meshes, no overlap, face contacts, connectivity, support, shared
canonical meshes) is :mod:`tests.test_procedural`.
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from assembly_sim.datasets import procedural
from assembly_sim.geometry import primitives as prim
from assembly_sim.geometry import solids

CONCAVE = 0.85
MIN_CONCAVE_FRACTION = 0.25
NEW_CATEGORIES = ("bench", "desk")


def _concave(vertices: np.ndarray, faces: np.ndarray) -> bool:
    m = trimesh.Trimesh(vertices, faces, process=False)
    return bool(m.volume <= CONCAVE * m.convex_hull.volume)


def _fraction(category: str, seeds) -> tuple[int, int]:
    concave = total = 0
    for s in seeds:
        asm = procedural.generate(category, s)
        concave += sum(_concave(p.vertices, p.faces) for p in asm.parts)
        total += asm.n_parts
    return concave, total


def test_the_concavity_measure():
    """Convex solids are not concave, the shapes real products are made of are."""
    assert not _concave(*prim.box((0.5, 0.3, 0.1)).as_tuple())
    assert not _concave(*prim.cone_frustum(0.02, 0.03, 0.7, 16).as_tuple())
    assert _concave(*solids.open_box((0.4, 0.3, 0.15), 0.012).as_tuple())
    frame = solids.profile(
        solids.rectangle_ring(-0.2, 0, 0.2, 0.5), 0.03, "yz", [solids.rectangle_ring(-0.15, 0.05, 0.15, 0.45)]
    )
    assert _concave(*frame.as_tuple())


@pytest.mark.parametrize("category", procedural.CATEGORIES)
def test_every_category_has_concave_parts(category):
    concave, total = _fraction(category, range(len(procedural.TEMPLATES[category])))
    assert concave >= 0.15 * total, (category, concave, total)


def test_a_quarter_of_all_parts_are_concave():
    concave = total = 0
    for category in procedural.CATEGORIES:
        c, t = _fraction(category, range(len(procedural.TEMPLATES[category])))
        concave, total = concave + c, total + t
    assert concave >= MIN_CONCAVE_FRACTION * total, (concave, total)


@pytest.mark.slow
@pytest.mark.parametrize("category", procedural.CATEGORIES)
def test_fifty_seeds_are_a_quarter_concave(category):
    concave, total = _fraction(category, range(50))
    assert concave >= MIN_CONCAVE_FRACTION * total, (category, concave, total, concave / total)


@pytest.fixture(scope="module")
def judge():
    from assembly_sim.physics.config import PhysicsConfig
    from assembly_sim.physics.judge import Judge

    j = Judge(PhysicsConfig(modes=("jointed",)))
    yield j
    j.close()


def _implausible(judge, category: str, seeds, template: str | None = None) -> list[str]:
    out = []
    for s in seeds:
        asm = procedural.generate(category, s, template=template)
        v = judge(asm)
        if not v.plausible:
            out.append(
                f"{asm.id} ({asm.metadata['template']}): connected={v.connected} rooted={v.rooted} "
                f"stable={v.jointed_stable} new pairs={v.new_interpenetrating_pairs} "
                f"unsupported={v.unsupported_parts}"
            )
    return out


@pytest.mark.parametrize(
    "category,template", [(c, t) for c in procedural.CATEGORIES for t in procedural.TEMPLATES[c]]
)
def test_every_template_is_plausible_to_the_judge(judge, category, template):
    problems = _implausible(judge, category, (7,), template)
    assert not problems, "\n".join(problems)


@pytest.mark.slow
@pytest.mark.parametrize("category", procedural.CATEGORIES)
def test_fifty_seeds_are_plausible_to_the_judge(judge, category):
    problems = _implausible(judge, category, range(50))
    assert not problems, "\n".join(problems)


@pytest.mark.parametrize("category", procedural.CATEGORIES)
def test_every_template_is_deterministic(category):
    for template in procedural.TEMPLATES[category]:
        a = procedural.generate(category, 3, template=template)
        b = procedural.generate(category, 3, template=template)
        assert a.metadata == b.metadata and a.groups == b.groups and a.order == b.order
        assert np.array_equal(a.poses, b.poses)
        for pa, pb in zip(a.parts, b.parts, strict=True):
            assert np.array_equal(pa.vertices, pb.vertices) and np.array_equal(pa.faces, pb.faces)
            assert np.array_equal(pa.points, pb.points)


def _manual_problems(category: str, seeds, templates) -> None:
    from tests.test_manual import _check_ground_truth_manual

    for template in templates:
        for s in seeds:
            _check_ground_truth_manual(procedural.generate(category, s, template=template))


@pytest.mark.parametrize("category", NEW_CATEGORIES)
def test_new_categories_manuals_show_every_step(category):
    _manual_problems(category, (0,), procedural.TEMPLATES[category])


@pytest.mark.slow
@pytest.mark.parametrize("category", procedural.CATEGORIES)
def test_every_templates_manuals_show_every_step(category):
    _manual_problems(category, range(1, 11), procedural.TEMPLATES[category])
