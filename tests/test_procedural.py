"""Procedural furniture, checked with methods independent of how the generator builds it.

- gaps: exact mesh-to-mesh distance (python-fcl BVH distance on the posed meshes);
- face contact: area of one part's surface samples lying on the other (trimesh closest points);
- overlap: boolean intersection volume (trimesh + manifold3d);
- connectivity: union-find over the measured contacts (not the declared joints);
- support: the centre of mass (trimesh mass properties) over the convex hull of floor contacts.
"""

from __future__ import annotations

import json

import fcl
import numpy as np
import pytest
import trimesh
from scipy.spatial import Delaunay

from assembly_sim.datasets import procedural
from assembly_sim.datasets.procedural import builder
from assembly_sim.geometry.sampling import GROUP_TOLERANCE

CHECK_SEEDS = range(10)
TOUCH = 1e-3  # parts this close touch (normalised units)
APART = 5e-3  # parts that do not touch keep at least this gap (the physics contact threshold)
MAX_OVERLAP = 1e-3  # intersection volume / smaller part volume
MIN_CONTACT_AREA = 2e-5  # a touching pair must share a face patch, not an edge
MIN_THICKNESS = 0.01
MAX_FACES = 2000  # concave parts have a few hundred faces; CoACD and the judge run on every one


def _world(asm) -> list[trimesh.Trimesh]:
    return [trimesh.Trimesh(asm.world_vertices(i), p.faces, process=False) for i, p in enumerate(asm.parts)]


def _fcl(m: trimesh.Trimesh) -> fcl.CollisionObject:
    model = fcl.BVHModel()
    model.beginModel(len(m.vertices), len(m.faces))
    model.addSubModel(np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int32))
    model.endModel()
    return fcl.CollisionObject(model, fcl.Transform())


def _gap(a: fcl.CollisionObject, b: fcl.CollisionObject) -> float:
    return float(fcl.distance(a, b, fcl.DistanceRequest(), fcl.DistanceResult()))


def _contact_area(a: trimesh.Trimesh, b: trimesh.Trimesh, n: int = 3000, tol: float = 1e-6) -> float:
    """Area of ``a``'s surface within ``tol`` of ``b``, estimated from ``n`` uniform samples."""
    pts, _ = trimesh.sample.sample_surface(a, n, seed=0)
    lo, hi = b.bounds
    near = pts[np.all((pts >= lo - tol) & (pts <= hi + tol), axis=1)]
    if len(near) == 0:
        return 0.0
    _, dist, _ = trimesh.proximity.closest_point(b, near)
    return float((dist < tol).sum()) / n * a.area


def _overlap_fraction(a: trimesh.Trimesh, b: trimesh.Trimesh) -> float:
    with np.errstate(all="ignore"):
        inter = trimesh.boolean.intersection([a, b], engine="manifold")
        vol = abs(float(inter.volume)) if len(inter.faces) else 0.0
    return vol / min(a.volume, b.volume)


def _components(n: int, edges) -> int:
    parent = list(range(n))

    def root(x: int) -> int:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    for i, j in edges:
        parent[root(i)] = root(j)
    return len({root(i) for i in range(n)})


def _problems(asm) -> list[str]:
    """Everything physically or conventionally wrong with a ground-truth assembly."""
    out: list[str] = []
    meshes = _world(asm)
    n = len(meshes)
    name = [f"{i}:{p.label}" for i, p in enumerate(asm.parts)]
    allv = np.concatenate([m.vertices for m in meshes])
    lo_all, hi_all = allv.min(axis=0), allv.max(axis=0)
    if abs(np.linalg.norm(hi_all - lo_all) - 1.0) > 1e-6:
        out.append(f"AABB diagonal {np.linalg.norm(hi_all - lo_all)}")
    if abs(lo_all[2]) > 1e-9:
        out.append(f"lowest point at z={lo_all[2]}")
    if np.abs(lo_all[:2] + hi_all[:2]).max() > 2e-9:
        out.append("not centred in x, y")
    for i, m in enumerate(meshes):
        if not (m.is_watertight and m.is_winding_consistent and m.volume > 0):
            out.append(f"{name[i]} is not a closed, outward mesh")
        if len(m.faces) > MAX_FACES:
            out.append(f"{name[i]} has {len(m.faces)} faces")
        thin = float(np.ptp(asm.parts[i].vertices, axis=0).min())
        if thin < MIN_THICKNESS:
            out.append(f"{name[i]} is {thin:.4f} thin")
    objs = [_fcl(m) for m in meshes]
    lo = np.array([m.bounds[0] for m in meshes])
    hi = np.array([m.bounds[1] for m in meshes])
    contacts = set()
    for i in range(n):
        for j in range(i + 1, n):
            if np.maximum(lo[j] - hi[i], lo[i] - hi[j]).max() > APART:
                continue  # boxes apart by more than APART: so are the meshes
            gap = _gap(objs[i], objs[j])
            if np.all(np.minimum(hi[i], hi[j]) - np.maximum(lo[i], lo[j]) > 1e-7):
                frac = _overlap_fraction(meshes[i], meshes[j])
                if frac > MAX_OVERLAP:
                    out.append(f"{name[i]} and {name[j]} overlap by {frac:.4f} of the smaller volume")
            if gap <= TOUCH:
                contacts.add((i, j))
                area = max(_contact_area(meshes[i], meshes[j]), _contact_area(meshes[j], meshes[i]))
                if area < MIN_CONTACT_AREA:
                    out.append(f"{name[i]} and {name[j]} meet without a face contact (area {area:.1e})")
            elif gap <= APART:
                out.append(f"{name[i]} and {name[j]} are {gap:.4f} apart: neither touching nor clearly apart")
    for i, j in asm.metadata["connections"]:
        if (i, j) not in contacts:
            out.append(f"declared joint {name[i]}-{name[j]} does not touch")
    if _components(n, contacts) != 1:
        out.append(f"contact graph has {_components(n, contacts)} components")
    floor = np.concatenate([m.vertices[m.vertices[:, 2] < 1e-7][:, :2] for m in meshes])
    vol = np.array([m.volume for m in meshes])
    com = (np.array([m.center_mass for m in meshes]) * vol[:, None]).sum(axis=0) / vol.sum()
    if len(floor) < 3 or Delaunay(floor).find_simplex(com[:2]) < 0:
        out.append(f"centre of mass {com[:2]} is not over the floor contacts")
    out += _group_problems(asm, meshes)
    return out


def _group_problems(asm, meshes: list[trimesh.Trimesh]) -> list[str]:
    out = []
    for g in asm.groups:
        ref = asm.parts[g[0]]
        for k in g[1:]:
            p = asm.parts[k]
            if not (np.array_equal(p.vertices, ref.vertices) and np.array_equal(p.faces, ref.faces)):
                out.append(f"group {g}: parts {g[0]} and {k} are not the same canonical mesh")
            if not np.array_equal(p.points, ref.points):
                out.append(f"group {g}: parts {g[0]} and {k} have different points")
            # Independently of the canonical frames: the posed meshes are congruent.
            a, b = meshes[g[0]], meshes[k]
            ia, ib = np.linalg.eigvalsh(a.moment_inertia), np.linalg.eigvalsh(b.moment_inertia)
            if abs(a.volume - b.volume) > 1e-9 or abs(a.area - b.area) > 1e-9 or np.abs(ia - ib).max() > 1e-9:
                out.append(f"group {g}: posed parts {g[0]} and {k} are not congruent")
    firsts = [g[0] for g in asm.groups]
    for x in range(len(firsts)):
        for y in range(x + 1, len(firsts)):
            a, b = asm.parts[firsts[x]], asm.parts[firsts[y]]
            if a.vertices.shape == b.vertices.shape and np.allclose(a.vertices, b.vertices, atol=1e-9):
                out.append(f"groups of parts {firsts[x]} and {firsts[y]} have the same geometry")
    return out


def _report(category: str, seeds) -> list[str]:
    out = []
    for s in seeds:
        asm = procedural.generate(category, s)
        out += [f"{asm.id} ({asm.metadata['template']}): {p}" for p in _problems(asm)]
    return out


@pytest.mark.parametrize("category", procedural.CATEGORIES)
def test_assemblies_are_physically_sensible(category):
    problems = _report(category, CHECK_SEEDS)
    assert not problems, "\n".join(problems)


@pytest.mark.parametrize(
    "category,template", [(c, t) for c in procedural.CATEGORIES for t in procedural.TEMPLATES[c]]
)
def test_every_template_is_physically_sensible(category, template):
    for seed in (101, 202):
        asm = procedural.generate(category, seed, template=template)
        assert asm.metadata["template"] == template
        problems = _problems(asm)
        assert not problems, f"{asm.id}: " + "\n".join(problems)


@pytest.mark.slow
@pytest.mark.parametrize("category", procedural.CATEGORIES)
def test_fifty_seeds_are_physically_sensible(category):
    problems = _report(category, range(50))
    assert not problems, "\n".join(problems)


def test_the_checks_catch_broken_assemblies():
    """The audit must fail on an overlap, a gap, an edge-only contact and a floating part."""
    from assembly_sim import build_assembly
    from assembly_sim.geometry import primitives as prim

    def asm(boxes):
        meshes = [prim.box(size, center).as_tuple() for size, center in boxes]
        a = build_assembly("t", "table", meshes, [f"b{i}" for i in range(len(boxes))])
        a.metadata["connections"] = []
        return a

    base = ((0.4, 0.4, 0.1), (0, 0, 0.05))
    good = asm([base, ((0.2, 0.2, 0.2), (0, 0, 0.2))])
    assert _problems(good) == []
    cases = {
        "overlap": ((0.2, 0.2, 0.2), (0, 0, 0.19)),
        "apart": ((0.2, 0.2, 0.2), (0, 0, 0.203)),
        "without a face contact": ((0.2, 0.2, 0.2), (0.3, 0.0, 0.2)),
        "components": ((0.2, 0.2, 0.2), (0, 0, 0.3)),
        "centre of mass": ((0.2, 0.2, 2.0), (0.25, 0, 1.1)),
    }
    for what, box in cases.items():
        problems = _problems(asm([base, box]))
        assert any(what in p for p in problems), (what, problems)


def test_generation_is_deterministic():
    for category in procedural.CATEGORIES:
        for seed in (3, 11):
            a, b = procedural.generate(category, seed), procedural.generate(category, seed)
            assert a.id == b.id and a.metadata == b.metadata and a.groups == b.groups and a.order == b.order
            assert np.array_equal(a.poses, b.poses)
            for pa, pb in zip(a.parts, b.parts, strict=True):
                assert pa.label == pb.label
                assert np.array_equal(pa.vertices, pb.vertices) and np.array_equal(pa.faces, pb.faces)
                assert np.array_equal(pa.points, pb.points)
        x, y = procedural.design(category, 5), procedural.design(category, 6)
        assert x.n_parts != y.n_parts or any(
            va.shape != vb.shape or not np.allclose(va, vb)
            for (va, _), (vb, _) in zip(x.meshes, y.meshes, strict=True)
        )


def test_templates_per_category():
    assert set(procedural.CATEGORIES) >= {"chair", "table", "storage", "bench", "desk"}
    for category in procedural.CATEGORIES:
        names = procedural.TEMPLATES[category]
        assert len(names) >= 10 and len(set(names)) == len(names)
        chosen = {procedural.choose_template(category, s) for s in range(50)}
        assert chosen == set(names), (category, set(names) - chosen)


def test_part_counts_span_and_respect_the_limit():
    # One-piece concave parts (side frames, slatted boards, star bases) stand for what were groups
    # of boxes, as in real products, so counts are lower than a box generator's: every category
    # still spans 2 to 11+ parts in 50 seeds, and the whole set reaches 16+.
    everything = []
    for category in procedural.CATEGORIES:
        counts = [procedural.design(category, s).n_parts for s in range(50)]
        assert min(counts) <= 2 and max(counts) >= 11, (category, sorted(counts))
        assert 2 <= min(counts) and max(counts) <= 20
        everything += counts
    assert max(everything) >= 16 and len(set(everything)) >= 15


@pytest.mark.parametrize("category", procedural.CATEGORIES)
def test_max_parts_is_respected(category):
    for max_parts in (2, 4, 7, 11, 15):
        for s in range(10):
            d = procedural.design(category, s, max_parts=max_parts)
            assert d.n_parts <= max_parts, (category, s, max_parts, d.template)
            assert procedural.TEMPLATES[category].index(d.template) >= 0
    for name, spec in procedural._REGISTRY[category].items():
        for s in range(4):
            assert (
                procedural.design(category, s, max_parts=spec.min_parts, template=name).n_parts
                <= spec.min_parts
            )
        if spec.min_parts > 1:
            with pytest.raises(ValueError, match="at least"):
                procedural.design(category, 0, max_parts=spec.min_parts - 1, template=name)
    asm = procedural.generate(category, 4, max_parts=3)
    assert asm.n_parts <= 3
    assert not _problems(asm)


def test_unknown_category_and_bad_arguments():
    with pytest.raises(ValueError) as err:
        procedural.generate("sofa", 0)
    assert all(c in str(err.value) for c in procedural.CATEGORIES)
    with pytest.raises(ValueError, match="four_leg"):
        procedural.generate("chair", 0, template="bench")
    with pytest.raises(ValueError):
        procedural.generate("chair", -1)
    with pytest.raises(ValueError):
        procedural.generate("chair", 0, max_parts=1)
    with pytest.raises(ValueError):
        procedural.generate("chair", 0, max_parts=21)


def test_ids_and_metadata():
    for category in procedural.CATEGORIES:
        asm = procedural.generate(category, 42)
        assert asm.id == f"{category}_000042" and asm.category == category
        meta = asm.metadata
        assert meta["source"] == "procedural" and meta["seed"] == 42
        assert asm.parts_touch  # refined with no joint allowance
        assert meta["template"] == procedural.choose_template(category, 42)
        json.dumps(meta)
        assert all(0 <= i < j < asm.n_parts for i, j in meta["connections"])
        assert all(p.label for p in asm.parts)
        same = procedural.generate(category, 42, template=meta["template"])
        assert same.id == asm.id and np.array_equal(same.poses, asm.poses)
        other = next(t for t in procedural.TEMPLATES[category] if t != meta["template"])
        assert procedural.generate(category, 42, template=other).id == f"{category}_000042_{other}"


def test_design_check_flags_accidental_twins_and_thin_parts():
    from assembly_sim.geometry import primitives as prim

    def design(sizes):
        b = builder.Builder()
        z = 0.0
        for size in sizes:
            b.add(prim.box(size), "box", at=(0, 0, z + size[2] / 2), joins=[len(b) - 1] if len(b) else [])
            z += size[2]
        return b.design("storage", "test", 0)

    assert builder.design_problem(design([(0.5, 0.4, 0.3), (0.3, 0.3, 0.2)])) is None
    # Same diagonal, different shape: the grouping rule would call them equivalent.
    twin = design([(0.5, 0.4, 0.3), (0.5, 0.3, 0.4 + GROUP_TOLERANCE / 10)])
    assert "near-equal" in builder.design_problem(twin)
    assert "thin" in builder.design_problem(design([(1.0, 1.0, 0.5), (1.0, 1.0, 0.005)]))
    # Identical shapes are recognised as shared geometry, never as twins.
    same = design([(0.5, 0.4, 0.3), (0.5, 0.4, 0.3)])
    assert same.share == [0, 0] and builder.design_problem(same) is None


def test_fit_budget_reduces_in_order():
    steps = [("slats", 4), ("arms", 0), ("slats", 2)]
    assert builder.fit_budget(8, {"slats": 6, "arms": 4}, steps, 11) == {"slats": 2, "arms": 0}
    assert builder.fit_budget(8, {"slats": 6, "arms": 4}, [("slats", 4), ("arms", 0)], 14) == {
        "slats": 4,
        "arms": 0,
    }
    assert builder.fit_budget(2, {"x": 3}, [("x", 0)], 20) == {"x": 3}
    with pytest.raises(builder.DoesNotFit):
        builder.fit_budget(8, {"slats": 6}, [("slats", 2)], 9)


def test_a_nearly_sharp_corner_is_drawn_sharp():
    """desk seed 370 drew a 0.01 mm corner radius, whose arc the convex-ring check refused."""
    from assembly_sim.datasets.procedural.components import MIN_CORNER, slab

    assert len(slab(0.8, 0.5, 0.02, corner=MIN_CORNER / 100).vertices) == 8
    assert procedural.generate("desk", 370).n_parts >= 2
