"""How refinements are ranked: what a refinement must improve, and when it replaces a prediction."""

from __future__ import annotations

import dataclasses

from assembly_sim.physics.verdict import Verdict


def verdict_rank(v: Verdict) -> tuple[bool, bool, bool]:
    """What a refinement must improve: (plausible with no interpenetrating pair at all,
    plausible, no interpenetrating pair); larger is better."""
    clear = not v.interpenetrating_pairs
    return (bool(v.plausible) and clear, bool(v.plausible), clear)


def candidate_rank(v: Verdict) -> tuple:
    """Which of several refinements is better: :func:`verdict_rank`, then the fewer overlapping
    pairs (the joint allowance of a judge without ground truth forgives overlaps that an
    evaluation against the ground truth may not)."""
    return (*verdict_rank(v), -len(v.interpenetrating_pairs))


def rank_before_statics(v: Verdict) -> tuple:
    """The best :func:`candidate_rank` that a verdict judged up to its contact graph (a
    ``Judge.judge_parts`` screen) can end with: the stability checks can only take plausible
    away."""
    may = bool(not v.new_interpenetrating_pairs and v.connected and v.rooted)
    return candidate_rank(dataclasses.replace(v, plausible=may))


def keep_refinement(before: Verdict, after: Verdict) -> bool:
    """Whether refined poses judged ``after`` replace a prediction judged ``before``: when they
    rank better (:func:`candidate_rank`) and are plausible or clear of interpenetration (a
    depenetration: an assembly that cannot be made to stand can still be made possible).
    What such a refinement moved for nothing,
    :func:`~assembly_sim.refine.refinement.relax` puts back."""
    if not candidate_rank(after) > candidate_rank(before):
        return False
    return bool(after.plausible) or not after.interpenetrating_pairs
