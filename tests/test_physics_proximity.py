import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from assembly_sim import pose as P
from assembly_sim.physics.collision import convex_hull_of
from assembly_sim.physics.contact import graph_from_proximity
from assembly_sim.physics.interpenetration import penetration_from_proximity
from assembly_sim.physics.proximity import proximity
from assembly_sim.physics.shape import part_shapes
from tests.physics_scenes import box_hulls, pose

ROOT = Path(__file__).resolve().parents[1]
# How far B is sunk into A (negative: a gap); flush and within float32 rounding of flush mostly.
_SINKS = (0.0, 0.0, 0.0, 0.0, 1e-12, -1e-12, 1e-9, -1e-9, 3e-8, -3e-8, 1e-6, -1e-6, 1e-3, 0.02, -0.02)


def _library(rng: np.random.Generator) -> list[list[tuple[np.ndarray, np.ndarray]]]:
    """Boxes and cylinder hulls (prisms of 6 to 32 sides) of assorted sizes, one hull each."""
    out = [box_hulls(*rng.uniform(0.02, 0.6, 3)) for _ in range(12)]
    for _ in range(4):
        m = trimesh.creation.cylinder(rng.uniform(0.01, 0.2), rng.uniform(0.02, 0.8),
                                      sections=int(rng.integers(6, 33)))
        out.append([convex_hull_of(m.vertices)])
    return out


def _quarter_turns(rng: np.random.Generator) -> np.ndarray:
    """A random rotation (wxyz) that maps the axes onto the axes: quarter turns about x, y, z."""
    q = np.array([1.0, 0.0, 0.0, 0.0])
    for axis in np.eye(3):
        q = P.quat_multiply(P.axis_angle_to_quat(np.pi / 2 * rng.integers(0, 4) * axis), q)
    return q


def _flush_pair(rng: np.random.Generator, shapes: list) -> tuple[int, int, np.ndarray, float]:
    """Indices of two library shapes, poses ``(2, 7)`` putting B on a face of A sunk by ``sink``."""
    ia, ib = (int(k) for k in rng.integers(len(shapes), size=2))
    sa, sb = shapes[ia], shapes[ib]
    qa = _quarter_turns(rng) if rng.random() < 0.3 else P.random_quat(rng)
    ra = P.quat_to_matrix(qa)
    normals = sa.axes(0).face_normals
    n = normals[rng.integers(len(normals))]
    turn = np.pi / 2 * rng.integers(0, 4) if rng.random() < 0.5 else rng.uniform(0, np.pi)
    qb = P.quat_multiply(qa, P.quat_multiply(P.axis_angle_to_quat(n * turn), _quarter_turns(rng)))
    rb = P.quat_to_matrix(qb)
    nw = ra @ n
    sink = float(rng.choice(_SINKS))
    ta = rng.normal(0, 0.4, 3)
    va = sa.stacked @ ra.T + ta
    top = (va @ nw).max()
    face = va[va @ nw > top - 1e-9]
    # B's centre over a random point of A's face (over its centroid 30 % of the time).
    target = face.mean(axis=0)
    if rng.random() < 0.7:
        target = target + rng.uniform(0, 1) * (face[rng.integers(len(face))] - target)
    bottom = (sb.stacked @ rb.T @ nw).min()
    tb = target + (top - sink - bottom - target @ nw) * nw
    poses = np.stack([np.r_[ta, qa], np.r_[tb, qb]])
    if rng.random() < 0.8:  # float32 round trip, as the env's actions have
        poses = poses.astype(np.float32).astype(np.float64)
        poses[:, 3:] = P.normalize_quat(poses[:, 3:])
    elif rng.random() < 0.5:  # a turn of a few 1e-8 rad
        poses[:, 3:] = P.quat_multiply(P.axis_angle_to_quat(rng.normal(0, 4e-8, (2, 3))), poses[:, 3:])
    return ia, ib, poses, sink


def _stress(seed: int, n: int) -> None:
    """Child process of the stress test: ``n`` near-flush pairs through :func:`proximity` and
    the interpenetration and contact checks built on it; prints the outcome counts as JSON."""
    rng = np.random.default_rng(seed)
    shapes = part_shapes(_library(rng))
    counts = {"overlapping": 0, "touching": 0, "apart": 0}
    for k in range(n):
        ia, ib, poses, sink = _flush_pair(rng, shapes)
        pair = [shapes[ia], shapes[ib]]
        prox = proximity(pair, poses)
        d = prox.min_distance(0, 1)
        counts["overlapping" if d < 0 else "touching" if d <= prox.margin else "apart"] += 1
        # Moving B out by the sink separates them: the depth is at most that (float32 noise aside).
        assert -d <= max(sink, 0.0) + 1e-6, (k, d, sink)
        # A gap along A's face normal is a lower bound of the distance.
        assert d >= -sink - 1e-6, (k, d, sink)
        pen = penetration_from_proximity(pair, prox)
        assert pen.max_depth == max(0.0, -d) and 0.0 <= pen.max_overlap_fraction <= 1.0
        assert graph_from_proximity(prox).edges == ([(0, 1)] if d <= prox.margin else [])
    print(json.dumps(counts), flush=True)


def test_stress_near_flush_pairs_never_abort():
    # FCL's signed distance (EPA) aborts the process with std::logic_error on 8 of these 3000
    # pairs (measured; the first at pair 166), so they run in a child that must exit cleanly.
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    run = subprocess.run(
        [sys.executable, "-c", "from tests.test_physics_proximity import _stress; _stress(11, 3000)"],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=120,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    counts = json.loads(run.stdout.strip().splitlines()[-1])
    assert min(counts.values()) > 300, counts


def test_signed_distances_of_cubes():
    cube = box_hulls(0.2, 0.2, 0.2)
    shapes = part_shapes([cube, cube])
    sunk = proximity(shapes, np.stack([pose((0, 0, 0.1)), pose((0.05, 0, 0.27))]))
    assert sunk.hull_pairs[(0, 1)][0][2] == pytest.approx(-0.03, abs=1e-12)
    near = proximity(shapes, np.stack([pose((0, 0, 0.1)), pose((0.05, 0, 0.304))]))
    assert near.hull_pairs[(0, 1)][0][2] == pytest.approx(0.004, abs=1e-6)
    far = proximity(shapes, np.stack([pose((0, 0, 0.1)), pose((0.05, 0, 0.306))]))
    assert far.hull_pairs == {} and far.min_distance(0, 1) == float("inf")
    turned = proximity(shapes, np.stack([pose((0, 0, 0.1)), pose((0, 0, 0.33), (0.3, 0.4, 0.0))]))
    assert turned.min_distance(1, 0) < 0
