"""Tests of jointed stability as static equilibrium (:mod:`assembly_sim.physics.statics`)."""

from __future__ import annotations

import numpy as np
from scipy.optimize import linprog

from assembly_sim.datasets.procedural import generate
from assembly_sim.physics import statics
from assembly_sim.physics.config import PhysicsConfig
from assembly_sim.physics.judge import Judge, assembly_surfaces
from assembly_sim.physics.statics import static_equilibrium
from assembly_sim.physics.surface_query import ContactPatch

STRENGTH = 1e5


def _cantilever(joint_areas: list[float]) -> float:
    """A 1 kg shelf glued only to the side of a 5 kg upright standing on the floor: the joint
    carries it. Joint points (at the shelf's end face, x = 0.1) get ``joint_areas``; returns
    the joint utilisation."""
    corners = np.array([[x, y, 0.0] for x in (-0.1, 0.1) for y in (-0.1, 0.1)])
    floor = ContactPatch(corners, np.tile([0.0, 0.0, 1.0], (4, 1)), np.zeros((0, 3)), np.zeros(0))
    face = np.array([[0.1, y, z] for y in (-0.1, 0.1) for z in (0.45, 0.55)])
    points = np.resize(face, (len(joint_areas), 3))  # the face's corners, repeated as needed
    side = ContactPatch(face, np.tile([1.0, 0.0, 0.0], (4, 1)), points, np.asarray(joint_areas))
    masses, coms = np.array([1.0, 5.0]), np.array([[0.3, 0.0, 0.5], [0.0, 0.0, 0.5]])
    result = static_equilibrium(masses, coms, np.zeros(2), coms, {(0, 1): side}, {1: floor},
                                [0, 1], friction=0.6, joint_strength=STRENGTH)
    return result.utilisation


def test_a_glued_cantilever_is_held_by_its_joint_alone():
    u = _cantilever([1e-3] * 4)
    assert 0 < u < 1
    assert not np.isfinite(_cantilever([1e-9] * 4))  # a joint of next to no area holds nothing


def test_joint_points_without_area_change_nothing_and_keep_the_program_well_scaled(monkeypatch):
    # Vertex samples carry no area: as columns they held nothing but cost the inverse of their
    # capacity (1e300), which stalled HiGHS for over 10 minutes on a refined chair.
    u = _cantilever([1e-3] * 4)
    costs = []

    def recording(c, **kwargs):
        costs.append(np.asarray(c))
        return linprog(c, **kwargs)

    monkeypatch.setattr(statics, "linprog", recording)
    assert np.isclose(_cantilever([1e-3] * 4 + [0.0] * 4), u, rtol=1e-9)
    assert not np.isfinite(_cantilever([0.0] * 4))
    assert all(np.all(c < 1e10) for c in costs)


# A refinement trial of procedural desk seed 1000070 (17 parts): on its program HiGHS's dual
# simplex ran 324 s into "numerical difficulties".
STALLED_DESK = np.array([
    [-0.009706945, 0.003186879, 0.471691977, 0.999994342, -0.000412604, -0.003336009, -0.000131228],
    [-0.358782658, 0.004198525, 0.228747477, 0.692597512, -0.005143461, -0.721296443, -0.003697613],
    [-0.101245495, 0.0097821, 0.226342046, 0.71625969, -0.012490563, -0.697553167, -0.015349965],
    [-0.231400417, -0.009636248, 0.454079863, 0.716107724, -0.002559136, -0.002087754, 0.697981962],
    [-0.242493719, -0.013674176, 0.012439862, 0.961943315, -0.024844674, -0.014116288, 0.271750864],
    [-0.233806838, 0.001106661, 0.061989774, 0.709303932, -0.002502773, 0.000450245, 0.704898195],
    [-0.223502426, -0.225639421, 0.097479561, 0.889508076, -0.434924377, -0.061801234, -0.125685228],
    [-0.22682097, -0.012167498, 0.104138321, 0.726651045, -0.022265764, -0.030069385, 0.685987118],
    [-0.245267019, -0.00470231, 0.169241279, 0.632847786, -0.136544898, -0.130312935, 0.750917911],
    [-0.232087201, -0.219804395, 0.188684714, 0.92334559, -0.378288684, 0.020560082, 0.062513003],
    [-0.22499381, -0.013007932, 0.240416795, 0.843707428, 0.046301856, -0.000146186, 0.534802666],
    [-0.246682677, -0.007675639, 0.298453742, 0.690259562, -0.010098214, -0.010803088, 0.723410711],
    [-0.24388647, -0.175789178, 0.294308313, 0.969822291, -0.236767564, 0.01470787, 0.056298524],
    [-0.240894729, -0.01858102, 0.341531662, 0.711476531, 0.016132006, -0.017509525, 0.702306429],
    [-0.25515331, 0.010122921, 0.408293225, 0.71086255, 0.006768741, -0.017440546, 0.703082106],
    [-0.238775384, -0.21196329, 0.396222896, 0.593048978, -0.804751913, -0.025544229, -0.003841838],
    [0.353583246, 0.001028521, 0.234796408, 0.707917415, 0.003702823, -0.706282102, 0.002194323],
])


def test_a_program_the_simplex_stalls_on_is_settled_by_the_interior_point_method(monkeypatch):
    methods = []

    def recording(c, **kwargs):
        methods.append(kwargs["method"])
        return linprog(c, **kwargs)

    monkeypatch.setattr(statics, "linprog", recording)
    desk = generate("desk", 1_000_070)
    verdict = Judge(PhysicsConfig(modes=("jointed",))).judge_parts(assembly_surfaces(desk), STALLED_DESK)
    assert methods == ["highs-ds", "highs-ipm"]
    assert not verdict.plausible  # no forces balance it: the interior point method's answer


def test_a_simplex_out_of_iterations_hands_over_to_the_interior_point_method(monkeypatch):
    # The simplex is stopped by a count of iterations, not by a clock: a loaded machine gives the
    # same verdicts.
    settled = _cantilever([1e-3] * 4)
    methods = []

    def recording(c, **kwargs):
        methods.append((kwargs["method"], kwargs.get("options")))
        return linprog(c, **kwargs)

    monkeypatch.setattr(statics, "linprog", recording)
    monkeypatch.setattr(statics, "SIMPLEX_ITERATIONS", 1)
    assert np.isclose(_cantilever([1e-3] * 4), settled, rtol=1e-4)
    assert methods == [("highs-ds", {"maxiter": 1}), ("highs-ipm", None)]
