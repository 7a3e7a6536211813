"""Geometric metrics against an independent pure-python reference and hand-made cases."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from assembly_sim import pose as P
from assembly_sim.assembly import Assembly, Part
from assembly_sim.metrics import aggregate, assembly_metrics, chamfer, kendall_tau, match_parts
from assembly_sim.metrics.chamfer import chamfer_matrix, nearest_sq_distances
from tests.common import assert_close, box_table

# ---------------------------------------------------------------- pure-python reference


def ref_chamfer(a, b, mode="manual_pa"):
    """Chamfer distance by explicit loops (no numpy vector ops)."""
    a = [tuple(map(float, p)) for p in a]
    b = [tuple(map(float, p)) for p in b]

    def one_way(src, dst):
        total = 0.0
        for p in src:
            best = math.inf
            for q in dst:
                d = (p[0] - q[0]) ** 2 + (p[1] - q[1]) ** 2 + (p[2] - q[2]) ** 2
                best = min(best, d)
            total += best if mode == "manual_pa" else math.sqrt(best)
        return total / len(src)

    if mode == "manual_pa":
        return one_way(a, b) + one_way(b, a)
    return 0.5 * (one_way(a, b) + one_way(b, a))


def ref_transform(pose, points):
    """Apply a pose via an explicitly written quaternion rotation."""
    tx, ty, tz, w, x, y, z = (float(v) for v in pose)
    n = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    out = []
    for px, py, pz in np.asarray(points, dtype=np.float64).tolist():
        # v' = v + 2 w (u x v) + 2 u x (u x v), u = (x, y, z)
        cx, cy, cz = y * pz - z * py, z * px - x * pz, x * py - y * px
        ccx, ccy, ccz = y * cz - z * cy, z * cx - x * cz, x * cy - y * cx
        out.append((px + 2 * (w * cx + ccx) + tx, py + 2 * (w * cy + ccy) + ty, pz + 2 * (w * cz + ccz) + tz))
    return out


def ref_kendall(pred_order, gt_order):
    n = len(gt_order)
    ps = {p: s for s, p in enumerate(pred_order)}
    gs = {p: s for s, p in enumerate(gt_order)}
    conc = disc = 0
    for i in range(n):
        for j in range(i + 1, n):
            s = (ps[i] - ps[j]) * (gs[i] - gs[j])
            conc += s > 0
            disc += s < 0
    return (conc - disc) / (n * (n - 1) / 2)


def ref_metrics(asm, poses, order, mode="manual_pa", threshold=0.01):
    """The DESIGN definitions with brute-force matching over all permutations of each group."""
    n = asm.n_parts
    canon = [p.points for p in asm.parts]
    gt = [ref_transform(asm.poses[i], canon[i]) for i in range(n)]
    pred = [ref_transform(poses[i], canon[i]) for i in range(n)]
    matched = list(range(n))
    for g in asm.groups:
        best, best_perm = math.inf, None
        for perm in itertools.permutations(g):
            cost = sum(min(ref_chamfer(pred[perm[k]], gt[g[k]]), 1.0) for k in range(len(g)))
            if cost < best:
                best, best_perm = cost, perm
        for k, gi in enumerate(g):
            matched[gi] = best_perm[k]
    moved = [ref_transform(poses[matched[i]], canon[i]) for i in range(n)]
    part_cd = [ref_chamfer(moved[i], gt[i], mode) for i in range(n)]
    ok = [(d <= threshold) if mode == "manual_pa" else (d < threshold) for d in part_cd]
    scd = ref_chamfer([p for m in moved for p in m], [p for g in gt for p in g]) * 1e3
    kt = None
    if order is not None:
        pred_step = {p: s for s, p in enumerate(order)}
        slot_order = sorted(range(n), key=lambda i: pred_step[matched[i]])
        kt = ref_kendall(slot_order, asm.order)
    return {"scd": scd, "pa": sum(ok) / n, "sr": float(all(ok)), "kt": kt, "part_cd": part_cd}


# ---------------------------------------------------------------- fixtures


def random_assembly(rng: np.random.Generator, groups: list[list[int]], n_points: int = 24) -> Assembly:
    """Parts with random points. Members of a group get slightly different points, so a metric that
    put the matched pose on the wrong part's points would disagree with the reference."""
    n = sum(len(g) for g in groups)
    verts = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    faces = np.array([[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]])
    points = [None] * n
    for g in groups:
        base = rng.normal(scale=0.1, size=(n_points, 3))
        for i in g:
            points[i] = (base + rng.normal(scale=0.005, size=base.shape)).astype(np.float32)
    parts = [Part(verts, faces, points[i]) for i in range(n)]
    poses = np.concatenate([rng.normal(scale=0.3, size=(n, 3)), P.random_quat(rng, n)], axis=1)
    order = [int(k) for k in rng.permutation(n)]
    return Assembly("rand", "test", parts, poses, groups, order)


def perturb(rng: np.random.Generator, poses: np.ndarray, sigma: float) -> np.ndarray:
    out = poses.copy()
    out[:, :3] += rng.normal(scale=sigma, size=(len(poses), 3))
    dq = P.axis_angle_to_quat(rng.normal(scale=sigma * 3, size=(len(poses), 3)))
    out[:, 3:] = P.quat_multiply(dq, poses[:, 3:])
    return out


# ---------------------------------------------------------------- chamfer


@pytest.mark.parametrize("mode", ["manual_pa", "image_pa"])
@pytest.mark.parametrize("sizes", [(7, 11), (150, 90)])  # brute-force path and k-d tree path
def test_chamfer_matches_reference(mode, sizes):
    rng = np.random.default_rng(sizes[0])
    a = rng.random((3, sizes[0], 3))
    b = rng.random((3, sizes[1], 3))
    got = chamfer(a, b, mode=mode)
    assert got.shape == (3,)
    assert_close(got, [ref_chamfer(a[k], b[k], mode) for k in range(3)], rtol=1e-9)


def test_chamfer_broadcasts_and_is_symmetric():
    rng = np.random.default_rng(1)
    a = rng.random((4, 20, 3))
    b = rng.random((20, 3))
    assert chamfer(a, b).shape == (4,)
    assert_close(chamfer(a, b), chamfer(b, a), rtol=1e-12)
    assert chamfer(a[0], b).shape == ()


@pytest.mark.parametrize("mode", ["manual_pa", "image_pa"])
@pytest.mark.parametrize("n_points", [9, 120])  # brute-force path and k-d tree path
def test_chamfer_matrix_equals_pairwise_chamfer(mode, n_points):
    rng = np.random.default_rng(n_points)
    a = rng.random((3, n_points, 3))
    b = rng.random((4, n_points + 5, 3))
    got = chamfer_matrix(a, b, mode)
    assert got.shape == (3, 4)
    want = [[ref_chamfer(a[i], b[j], mode) for j in range(4)] for i in range(3)]
    assert_close(got, want, rtol=1e-9)


def test_chamfer_identical_is_zero():
    a = np.random.default_rng(2).random((500, 3))
    assert float(chamfer(a, a)) == 0.0
    assert float(chamfer(a, a[::-1], mode="image_pa")) == 0.0


def test_single_point_moved_by_d():
    d = 0.037
    a = np.array([[0.1, 0.2, 0.3]])
    b = a + np.array([[0.0, d, 0.0]])
    assert_close(chamfer(a, b), 2 * d * d, rtol=1e-12)
    assert_close(chamfer(a, b, mode="image_pa"), d, rtol=1e-12)
    # In a cloud of P well-separated points each direction gains d^2 / P.
    grid = np.stack(np.meshgrid(*[np.arange(5.0)] * 3, indexing="ij"), -1).reshape(-1, 3)
    moved = grid.copy()
    moved[17, 2] += d
    assert_close(chamfer(grid, moved), 2 * d * d / len(grid), rtol=1e-9)


def test_nearest_sq_distances_rejects_bad_shapes():
    with pytest.raises(ValueError):
        nearest_sq_distances(np.zeros((5, 2)), np.zeros((5, 3)))
    with pytest.raises(ValueError):
        nearest_sq_distances(np.zeros((0, 3)), np.zeros((5, 3)))
    with pytest.raises(ValueError):
        chamfer(np.zeros((5, 3)), np.zeros((5, 3)), mode="l1")


# ---------------------------------------------------------------- whole-assembly metrics


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("mode", ["manual_pa", "image_pa"])
def test_assembly_metrics_match_reference(seed, mode):
    rng = np.random.default_rng(seed)
    asm = random_assembly(rng, [[0, 3, 5], [1], [2, 4], [6]])
    poses = perturb(rng, asm.poses, 0.02)
    # Swap two members of the first group: matching has to undo it.
    poses[[0, 3]] = poses[[3, 0]]
    order = [int(k) for k in rng.permutation(asm.n_parts)]
    threshold = 0.01 if mode == "manual_pa" else 0.02
    got = assembly_metrics(asm, poses, order, mode=mode, threshold=threshold)
    want = ref_metrics(asm, poses, order, mode=mode, threshold=threshold)
    assert_close(got["part_cd"], want["part_cd"], rtol=1e-8, atol=1e-12)
    assert_close(got["scd"], want["scd"], rtol=1e-8)
    assert got["pa"] == want["pa"] and got["sr"] == want["sr"]
    assert_close(got["kt"], want["kt"], rtol=1e-12)


def test_metrics_identity_and_figures_in_range():
    rng = np.random.default_rng(5)
    asm = random_assembly(rng, [[0, 1], [2], [3, 4, 5]])
    m = assembly_metrics(asm, asm.poses, asm.order)
    assert m["scd"] == 0.0 and m["pa"] == 1.0 and m["sr"] == 1.0
    assert_close(m["kt"], 1.0)
    assert m["part_cd"] == [0.0] * 6
    bad = perturb(rng, asm.poses, 0.3)
    m = assembly_metrics(asm, bad, None)
    assert m["kt"] is None
    assert 0.0 <= m["pa"] < 1.0 and m["sr"] == 0.0 and m["scd"] > 0


def test_permuted_identical_parts_score_perfectly():
    asm = box_table()
    legs = [g for g in asm.groups if len(g) == 4][0]
    poses = asm.poses.copy()
    poses[legs] = poses[np.roll(legs, 1)]
    m = assembly_metrics(asm, poses, asm.order)
    assert m["pa"] == 1.0 and m["sr"] == 1.0
    assert m["scd"] < 1e-9
    perm = match_parts(asm, poses)
    assert_close(poses[perm], asm.poses, atol=1e-9)
    # Without the matching the legs would be wrong: a leg moved to the next corner is far away.
    assert float(chamfer(asm.world_points(poses)[legs[0]], asm.world_points()[legs[0]])) > 0.05


def test_kt_follows_the_matching_of_equivalent_parts():
    asm = box_table()
    legs = [g for g in asm.groups if len(g) == 4][0]
    poses = asm.poses.copy()
    rolled = np.roll(legs, 1)
    poses[legs] = poses[rolled]
    # Predicted leg legs[k] sits in slot rolled[k], so it should carry that slot's step.
    rename = dict(zip(rolled, legs, strict=True))
    order = [int(rename.get(p, p)) for p in asm.order]
    assert_close(assembly_metrics(asm, poses, order)["kt"], 1.0)
    # Index by index the same prediction looks partly wrong.
    assert kendall_tau(order, asm.order) < 1.0


def test_reversed_order_gives_minus_one():
    asm = box_table()
    assert_close(assembly_metrics(asm, asm.poses, asm.order[::-1])["kt"], -1.0)
    assert_close(kendall_tau([0, 1, 2, 3], [0, 1, 3, 2]), 4 / 6)
    assert kendall_tau([0], [0]) is None
    with pytest.raises(ValueError):
        kendall_tau([0, 0, 1], [0, 1, 2])


def test_threshold_is_inclusive_for_manual_pa_and_strict_for_image_pa():
    asm = box_table()
    poses = asm.poses.copy()
    poses[0, 0] += 0.03  # slide the top
    cd = assembly_metrics(asm, poses)["part_cd"][0]
    assert cd > 0
    assert assembly_metrics(asm, poses, threshold=cd)["pa"] == 1.0
    cd_img = assembly_metrics(asm, poses, mode="image_pa")["part_cd"][0]
    assert cd_img > cd  # unsquared distances of a few centimetres exceed squared ones
    assert assembly_metrics(asm, poses, mode="image_pa", threshold=cd_img)["pa"] == 0.8
    assert assembly_metrics(asm, poses, mode="image_pa", threshold=cd_img * 1.0001)["pa"] == 1.0


def test_metrics_reject_bad_input():
    asm = box_table()
    with pytest.raises(ValueError, match="expected 5 poses"):
        assembly_metrics(asm, asm.poses[:4])
    nan = asm.poses.copy()
    nan[2, 1] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        assembly_metrics(asm, nan)
    with pytest.raises(ValueError, match="permutation"):
        assembly_metrics(asm, asm.poses, [0, 1, 2, 3, 3])
    with pytest.raises(ValueError, match="mode"):
        assembly_metrics(asm, asm.poses, mode="dgl")


def test_aggregate_means_over_shapes():
    recs = [
        {"scd": 1.0, "pa": 1.0, "sr": 1.0, "kt": 0.5, "part_cd": [0.0]},
        {"geometry": {"scd": 3.0, "pa": 0.5, "sr": 0.0, "kt": None, "part_cd": [0.0, 1.0]}},
    ]
    agg = aggregate(recs)
    assert agg == {"n": 2, "scd": 2.0, "pa": 0.75, "sr": 0.5, "kt": 0.5, "n_kt": 1}
    assert aggregate([]) == {"n": 0, "scd": None, "pa": None, "sr": None, "kt": None, "n_kt": 0}
