"""Tests of jointed stability as static equilibrium (:mod:`assembly_sim.physics.statics`)."""

from __future__ import annotations

import numpy as np
from scipy.optimize import linprog

from assembly_sim.physics import statics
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
