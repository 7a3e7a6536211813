
import numpy as np
import pytest
import trimesh

from assembly_sim import pose as P
from assembly_sim.physics.collision import HullCache
from assembly_sim.physics.interpenetration import interpenetration
from tests.common import box_stack, box_table
from tests.physics_scenes import box_hulls, pose


def test_overlapping_boxes_depth_and_fraction():
    cube = box_hulls(0.2, 0.2, 0.2)
    poses = np.stack([pose((0, 0, 0.1)), pose((0.05, 0.0, 0.27))])  # 0.03 vertical overlap, 0.05 offset
    res = interpenetration([cube, cube], poses)
    assert res.pairs == [(0, 1)]
    assert res.depth[(0, 1)] == pytest.approx(0.03, abs=1e-3)
    # Overlap 0.15 x 0.2 x 0.03 of a 0.2^3 cube.
    assert res.overlap_fraction[(0, 1)] == pytest.approx(0.15 * 0.2 * 0.03 / 0.008, rel=0.02)
    assert res.max_depth == res.depth[(0, 1)]
    assert res.interpenetrating_parts == [0, 1]
    assert res.depth_matrix(2)[1, 0] == res.depth[(0, 1)]


def test_fraction_is_relative_to_the_smaller_part():
    big, small = box_hulls(0.4, 0.4, 0.2), box_hulls(0.1, 0.1, 0.1)
    poses = np.stack([pose((0, 0, 0.1)), pose((0, 0, 0.2))])  # the small cube half sunk into the big box
    res = interpenetration([big, small], poses)
    assert res.overlap_fraction[(0, 1)] == pytest.approx(0.5, rel=0.01)
    assert res.depth[(0, 1)] == pytest.approx(0.05, abs=1e-3)


def test_rotated_overlap_matches_mesh_boolean():
    cube = box_hulls(0.2, 0.2, 0.2)
    poses = np.stack([pose((0, 0, 0.1)), pose((0.02, 0.01, 0.26), (0.3, 0.2, np.pi / 5))])
    res = interpenetration([cube, cube], poses)
    meshes = []
    for p in poses:
        m = trimesh.creation.box((0.2, 0.2, 0.2))
        m.apply_transform(P.pose_to_matrix(p))
        meshes.append(m)
    exact = meshes[0].intersection(meshes[1]).volume / 0.008
    assert res.overlap_fraction[(0, 1)] == pytest.approx(exact, rel=1e-3)


def test_crossing_bars_without_vertex_inside():
    # No vertex of either bar lies in the other: the interior point comes from the LP.
    bar_x, bar_y = box_hulls(1.0, 0.1, 0.1), box_hulls(0.1, 1.0, 0.1)
    poses = np.stack([pose((0, 0, 0.05)), pose((0, 0, 0.06))])
    res = interpenetration([bar_x, bar_y], poses)
    assert res.overlap_fraction[(0, 1)] == pytest.approx(0.1 * 0.1 * 0.09 / 0.01, rel=1e-6)


def test_flush_contact_is_not_interpenetration():
    cache_free = [box_hulls(0.2, 0.2, 0.2)] * 3
    poses = np.stack([pose((0, 0, 0.1 + 0.2 * k)) for k in range(3)])
    res = interpenetration(cache_free, poses)
    assert res.pairs == [] and res.max_depth < 1e-9 and res.max_overlap_fraction == 0.0


def test_small_overlap_below_thresholds():
    cube = box_hulls(0.2, 0.2, 0.2)
    poses = np.stack([pose((0, 0, 0.1)), pose((0, 0, 0.2985))])  # 0.0015 deep, 0.75 % of the volume
    res = interpenetration([cube, cube], poses)
    assert res.pairs == [] and res.depth[(0, 1)] == pytest.approx(0.0015, abs=1e-6)
    assert res.overlap_fraction[(0, 1)] == pytest.approx(0.0075, rel=1e-6)
    deeper = interpenetration([cube, cube], np.stack([pose((0, 0, 0.1)), pose((0, 0, 0.294))]))
    assert deeper.pairs == [(0, 1)]  # 0.006 deep


def test_indices_restrict_the_check():
    cube = box_hulls(0.2, 0.2, 0.2)
    poses = np.stack([pose((0, 0, 0.1)), pose((0, 0, 0.15)), pose((1, 0, 0.1))])
    assert interpenetration([cube] * 3, poses).pairs == [(0, 1)]
    assert interpenetration([cube] * 3, poses, indices=[0, 2]).pairs == []


def test_ground_truth_furniture_does_not_interpenetrate(tmp_path):
    cache = HullCache(tmp_path)
    for asm in (box_table(), box_table(leg="cylinder"), box_stack(3)):
        res = interpenetration(cache.assembly_hulls(asm), asm.poses)
        assert res.pairs == [], asm.id


def test_twenty_touching_parts_do_not_interpenetrate():
    # Its speed (about 5 ms on one core) is measured by scripts/bench_physics.py, not asserted here.
    cube = box_hulls(0.1, 0.1, 0.1)
    grid = np.stack([pose((0.1 * (k % 5), 0.1 * (k // 5), 0.05)) for k in range(20)])  # 20 touching cubes
    res = interpenetration([cube] * 20, grid)
    assert res.pairs == []


# A shelf plank resting flush on an apron (procedural table, seed 3): FCL's signed distance
# returns -0.18 here (EPA degenerates on the touching faces); fcl.collide gives ~1e-16.
_PLANK = (
    np.array([[-0.26812270765356866, -0.05601390556784363, 0.013515968366627154],
              [-0.26812270765356866, 0.056013905567844004, 0.013515968366624729],
              [0.26812270765356866, 0.05601390556784402, 0.013515968366624729],
              [0.26812270765356866, -0.056013905567843615, 0.013515968366627154],
              [-0.26812270765356866, -0.05601390556784421, -0.01351596836662484],
              [-0.26812270765356866, 0.05601390556784342, -0.013515968366627265],
              [0.26812270765356866, 0.056013905567843435, -0.013515968366627265],
              [0.26812270765356866, -0.0560139055678442, -0.01351596836662484]]),
    np.array([[1, 3, 2], [0, 3, 1], [5, 4, 1], [1, 4, 0], [5, 1, 6], [6, 1, 2], [0, 4, 7], [7, 3, 0],
              [7, 4, 5], [5, 6, 7], [2, 3, 7], [7, 6, 2]]),
)
_APRON = (
    np.array([[-0.29019341105031476, -0.03138509103486495, 0.009146461669195482],
              [0.29019341105031476, -0.03138509103486493, 0.009146461669195496],
              [0.29019341105031476, -0.03138509103486744, -0.009146461669186756],
              [-0.29019341105031476, -0.03138509103486746, -0.00914646166918677],
              [-0.29019341105031476, 0.03138509103486777, 0.00914646166918684],
              [0.29019341105031476, 0.03138509103486779, 0.009146461669186853],
              [0.29019341105031476, 0.03138509103486528, -0.009146461669195399],
              [-0.29019341105031476, 0.03138509103486526, -0.009146461669195412]]),
    np.array([[1, 5, 4], [0, 1, 4], [2, 1, 0], [0, 3, 2], [6, 5, 1], [1, 2, 6], [0, 4, 7], [7, 3, 0],
              [7, 2, 3], [7, 6, 2], [7, 4, 5], [5, 6, 7]]),
)
_PLANK_APRON_POSES = np.array([
    [-0.16804171670353135, 2.311115933264683e-33, 0.4970058800584508, 7.770307122422852e-15,
     -0.7071067811865474, -0.7071067811865477, 7.658835495366104e-15],
    [1.4997060439589344e-18, -0.24431208853168737, 0.45210482065695834, 0.7071067811864988,
     0.7071067811865963, 2.1057910267406767e-17, -4.320188260990585e-18],
])


def test_flush_contact_where_signed_distance_degenerates():
    from assembly_sim.physics.contact import contact_graph

    hulls = [[_PLANK], [_APRON]]
    res = interpenetration(hulls, _PLANK_APRON_POSES)
    assert res.pairs == [] and res.max_depth < 1e-9 and res.max_overlap_fraction == 0.0
    assert contact_graph(hulls, _PLANK_APRON_POSES).edges == [(0, 1)]
    sunk = _PLANK_APRON_POSES.copy()
    sunk[0, 2] -= 0.01  # now really 0.01 deep
    deep = interpenetration(hulls, sunk)
    assert deep.pairs == [(0, 1)] and deep.depth[(0, 1)] == pytest.approx(0.01, abs=1e-6)


def _sat_depth(va, vb, ra, rb):
    """Exact penetration depth of two boxes: the smallest overlap over the 15 separating axes."""
    best = np.inf
    for ax in [*ra.T, *rb.T, *(np.cross(x, y) for x in ra.T for y in rb.T)]:
        n = np.linalg.norm(ax)
        if n < 1e-9:
            continue
        pa, pb = va @ (ax / n), vb @ (ax / n)
        overlap = min(pa.max() - pb.min(), pb.max() - pa.min())
        if overlap <= 0:
            return 0.0
        best = min(best, overlap)
    return best


def test_depth_of_random_box_pairs_is_exact():
    rng = np.random.default_rng(7)
    for trial in range(120):
        ea, eb = rng.uniform(0.02, 0.4, 3), rng.uniform(0.02, 0.4, 3)
        qa = P.random_quat(rng)
        if trial % 3 == 0:  # b stacked on a's top face, turned, flush or slightly sunk
            ra = P.quat_to_matrix(qa)
            sink = [0.0, rng.uniform(0, 0.01)][trial % 2]
            t = ra @ np.r_[rng.uniform(-0.5, 0.5, 2) * ea[:2], (ea[2] + eb[2]) / 2 - sink]
            pb = np.r_[t, P.quat_multiply(qa, P.axis_angle_to_quat(np.r_[0, 0, rng.uniform(0, np.pi)]))]
        else:
            pb = np.r_[rng.normal(0, 0.15, 3), P.random_quat(rng)]
        poses = np.stack([np.r_[0, 0, 0, qa], pb])
        ha, hb = box_hulls(*ea), box_hulls(*eb)
        ra, rb = P.quat_to_matrix(poses[:, 3:])
        truth = _sat_depth(P.apply_pose(poses[0], ha[0][0]), P.apply_pose(poses[1], hb[0][0]), ra, rb)
        got = interpenetration([ha, hb], poses).depth.get((0, 1), 0.0)
        assert abs(got - truth) < 1e-9, (trial, got, truth)


_FLOAT32_TABLE = """
import numpy as np
from assembly_sim.datasets.procedural import generate
from assembly_sim.physics.collision import HullCache
from assembly_sim.physics.contact import contact_graph
from assembly_sim.physics.interpenetration import interpenetration
from envs.action import action_to_pose, pose_to_action

a = generate("table", 3)
hulls = HullCache({cache!r}).assembly_hulls(a)
poses = action_to_pose(pose_to_action(a.poses).astype(np.float32).astype(np.float64))
res = interpenetration(hulls, poses)
graph = contact_graph(hulls, poses)
print(res.pairs, res.max_depth, res.max_overlap_fraction, len(graph.edges), graph.connected)
"""


def test_float32_poses_of_a_flush_table_do_not_abort(tmp_path):
    # These poses made FCL's EPA throw std::logic_error (validateNearestFeatureOfPolytopeBeingEdge)
    # out of the signed distance, which aborted the process (exit status 134).
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    run = subprocess.run([sys.executable, "-c", _FLOAT32_TABLE.format(cache=str(tmp_path))], cwd=root,
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    pairs, depth, fraction, n_edges, connected = run.stdout.strip().splitlines()[-1].rsplit(" ", 4)
    assert pairs.rstrip() == "[]"
    assert float(depth) < 1e-6  # flush parts, moved by float32 rounding only
    assert float(fraction) < 1e-6  # a rounding sliver at most (9e-8 with the packages of 2026-12-18)
    assert int(n_edges) > 0 and connected == "True"


# The top and the third divider of procedural storage_000016 (generate("storage", 16), parts 3
# and 6): the divider's upper end is flush with the top's underside (z = 0.740367). FCL's signed
# distance gave -0.056 here (degenerate EPA); the exact depth is ~3e-16.
_TOP = np.array([
    [-0.27691646718382534, -0.12193326911875307, -0.011245203712614135],
    [0.27691646718382534, -0.12193326911875307, -0.011245203712614135],
    [0.27691646718382534, 0.12193326911875307, -0.011245203712614135],
    [-0.27691646718382534, 0.12193326911875307, -0.011245203712614135],
    [-0.27691646718382534, -0.12193326911875307, 0.011245203712614135],
    [0.27691646718382534, -0.12193326911875307, 0.011245203712614135],
    [0.27691646718382534, 0.12193326911875307, 0.011245203712614135],
    [-0.27691646718382534, 0.12193326911875307, 0.011245203712614135],
])
_DIVIDER = np.array([
    [-0.35893822458717356, -0.12193326911875307, 0.011245203712614138],
    [-0.35893822458717356, -0.12193326911875307, -0.011245203712614121],
    [-0.35893822458717356, 0.12193326911875307, -0.01124520371261411],
    [-0.35893822458717356, 0.12193326911875307, 0.011245203712614149],
    [0.3589382245871735, -0.12193326911875307, 0.011245203712614138],
    [0.3589382245871735, -0.12193326911875307, -0.011245203712614121],
    [0.3589382245871735, 0.12193326911875307, -0.01124520371261411],
    [0.3589382245871735, 0.12193326911875307, 0.011245203712614149],
])
_TOP_DIVIDER_POSES = np.array([
    [0.0, 0.0, 0.7516120603121892, 1.0, -5.813335039004355e-18, -3.320013899051232e-20,
     -2.198105057620189e-18],
    [0.1440808354482198, 2.465190328815662e-32, 0.38142863201240185, 0.7071067811865476,
     -1.0151105553355907e-16, -0.7071067811865476, -4.109607141026394e-17],
])


def test_divider_flush_under_a_storage_top():
    from assembly_sim.physics.collision import convex_hull_of
    from assembly_sim.physics.contact import contact_graph

    hulls = [[convex_hull_of(_TOP)], [convex_hull_of(_DIVIDER)]]
    res = interpenetration(hulls, _TOP_DIVIDER_POSES)
    assert res.pairs == [] and res.max_depth < 1e-12 and res.max_overlap_fraction == 0.0
    assert contact_graph(hulls, _TOP_DIVIDER_POSES).edges == [(0, 1)]
    sunk = _TOP_DIVIDER_POSES.copy()
    sunk[0, 2] -= 0.006  # the top lowered onto the divider: 0.006 deep
    deep = interpenetration(hulls, sunk)
    assert deep.pairs == [(0, 1)] and deep.depth[(0, 1)] == pytest.approx(0.006, abs=1e-12)
    top_volume = np.prod(np.ptp(_TOP, axis=0))
    overlap = 0.006 * np.ptp(_DIVIDER[:, 2]) * np.ptp(_DIVIDER[:, 1])  # divider's section x 0.006
    assert deep.overlap_fraction[(0, 1)] == pytest.approx(overlap / top_volume, rel=1e-9)
