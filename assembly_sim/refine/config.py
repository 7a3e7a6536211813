"""Every refinement setting in one object: :class:`RefineConfig`.

Lengths are relative to the shape (its bounding-box diagonal is 1, DESIGN "Conventions"), like
the judge's. The config enters the fingerprint of ``assembly-sim refine``'s partial results, so
a resume with other settings is refused.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from typing import Any

from assembly_sim.physics.config import PhysicsConfig


def _static_judge() -> PhysicsConfig:
    return PhysicsConfig(modes=("jointed",))


@dataclass(frozen=True)
class RefineConfig:
    """Refinement settings (DESIGN "Physics-aware refinement").

    Attributes:
        max_translation: farthest a part may move from its prediction.
        max_rotation_deg: most a part may turn from its prediction (degrees).
        wide_translation: when neither refinement (from the prediction, from its rotations
            squared) takes the overlaps out, it is refined once more from the prediction with
            the parts allowed this far from it, kept only when plausible and clear (on the
            500 held-out procedural predictions: plausible 0.800 -> 0.818, new
            interpenetration 0.116 -> 0.098, SCD rise 3.9% -> 4.2%; counted whatever it
            reached, new interpenetration 0.094 but SCD +6.6%)...
        wide_rotation_deg: ... and this far round (degrees).
        clearance: a surface reaching closer than this to another (or into it) is pushed out to
            it: touching, clear of interpenetration.
        hold: a face farther than this from a parallel face it faces is pulled in to it (well
            inside the judge's contact distance, so the contact counts); nearer ones are left
            as they are, so a plausible assembly stays as it is.
        capture: a near-contact: a face within this distance of a parallel face of another part
            (or of the floor) is closed onto it; farther ones are left alone.
        floor_capture: a part standing on the floor has its downward faces within this height
            of it pulled down onto it (at 0.05 a side frame tilted 4 degrees puts its lifted leg
            down: held-out chairs 0.51 -> 0.55 plausible, but real benches and SCD worse).
        square_deg: when the refinement leaves the assembly implausible or overlapping, it
            is refined again from the predicted rotations squared: each within this angle of
            one square to the assembly's axes (a signed permutation of them) replaced by it,
            when that turn moves no point of the part farther than ``square_move``
            (:mod:`~assembly_sim.refine.alignment`; 0: not tried).
        square_move: see ``square_deg``. A big board 10 degrees off square is as likely one
            turned a quarter turn the wrong way: squared, its far edge moves 0.064 and its
            chamfer distance to the ground truth can grow (one held-out storage unit lost SR
            so); at 0.04 the real products' squared refinements lose 0.04 plausible.
        parallel_deg: faces within this angle of each other are parallel (the judge's 20 degrees).
        penetration_weight: weight of a sample inside another part, per unit of sample area,
            against ``contact_weight`` for a near-contact sample.
        contact_weight: weight of a near-contact sample (per unit area).
        floor_weight: the same for a part's face near the floor (a leg that should stand on it).
        contact_share: a near contact weighs as if it covered at least this share of the smaller
            part's surface (a joint is a small part of it; the anchor would otherwise win).
        anchor_weight: pull back towards the prediction (per unit of squared displacement,
            relative to the mean surface area of the assembly's parts).
        rotation_anchor_weight: the same for a rotation, measured as the displacement it causes
            at the part's RMS radius.
        settle: first settle each part, in the manual's order, onto the parts placed before it
            (they stay put while it moves), then the joint pass.
        iterations: Gauss-Newton iterations per part when settling, at most.
        joint_iterations: Gauss-Newton iterations of the joint pass (every part moves: an
            overlap moves both of its parts), at most, per stage.
        stages: when an overlap deeper than ``depth_tolerance`` is left, the penetration weight
            grows by ``stage_factor`` and the solve goes on (the contact weight likewise when a
            near contact is left open), at most this many times in all.
        stage_factor: see ``stages``.
        depth_tolerance: see ``stages``.
        step: largest move of one iteration (translation; rotations likewise at the part's radius).
        rounds: the Gauss-Newton pass and the depenetration program run in turn at most this
            many times, until the judge calls the poses plausible and clear (the program can
            open a contact that the next pass closes); the later rounds count only when they
            get there. On the 500 held-out procedural predictions, plausible 0.746 at 1
            round (before relaxing), 0.788 at 3, 0.800 at 5; on the real products with
            ``noisy:0.01``, 0.58, 0.62 and 0.65.
        projection_iterations: iterations of the depenetration program after the joint pass
            (:mod:`~assembly_sim.refine.projection`; 0: none).
        keep: the program keeps a face contact within this distance (inside the judge's contact
            distance).
        close_price: what the program pays per unit of gap it leaves between faces facing each
            other within ``capture``, per sample, against 1 per unit of a part's move (taking a
            part out of another costs 1000, letting a face contact open 20).
        relax_move: a part the kept refinement moved farther than this (its surface, at most)
            is put back towards its prediction, all, half, a quarter or an eighth of the way,
            else its rotation alone all or half the way (a step back shorter than this is not
            tried), the first that the judge rates no worse with no overlap deeper
            (:func:`~assembly_sim.refine.refinement.relax`): the moves the verdict does not
            need cost geometry (on every 5th of the 500 held-out procedural predictions
            refinement raised SCD 14% unrelaxed, 12% relaxed once over the parts, with
            plausible unchanged; on all 500, 9.3% relaxed once, 3.9% over ``relax_passes``;
            0: not relaxed). Relaxed, any refinement that takes every
            overlap out is kept, plausible or not: keeping only those that moved no part 0.02
            or more gave new interpenetration 0.18 there (0.10 kept all), SCD 0.220 (0.222).
        relax_passes: relaxing goes over the parts again while a pass puts one back, at most
            this many passes (a part put back can make room for another; each pass may let an
            overlap deepen by ``depth_tolerance``).
        clear_move: a refinement that ends plausible but holds pairs the judge forgives as
            joints (judged alone, within ``joint_depth``) has each taken out by moving one of
            its parts at most this far, where the verdict stays plausible
            (:mod:`~assembly_sim.refine.clearing`; 0: not tried). The generator's furniture,
            refined with no allowance, never has such pairs. On the 26 real products with
            ``noisy:0.01``: plausible against the ground truth 0.654 -> 0.731.
        sample_spacing: the refinement measures each part at about one surface sample per
            this squared of area (the judge's own samples, thinned; the judge's spacing is
            0.008): fewer samples, faster refinement. The verdicts use every sample.
        physics: the judge's settings for the verdicts (static check only: no hulls, no
            simulation; judged alone, its joint allowance ``joint_depth`` applies).
        touching_joint_depth: the joint allowance instead for an assembly whose parts are
            modelled touching (:attr:`~assembly_sim.assembly.Assembly.parts_touch`: the
            generator's furniture): a product with no overlapping joints has none for the
            refinement to keep (None: ``physics.joint_depth``). On the 500 held-out procedural
            predictions, refined with the allowance: plausible 0.818, new interpenetration
            0.098, PA 0.97405 -> 0.97375 (two storage units), SCD +4.2%; without it: 0.818,
            0.092, PA unchanged, SCD +2.9%.
    """

    max_translation: float = 0.04
    max_rotation_deg: float = 6.0
    wide_translation: float = 0.06
    wide_rotation_deg: float = 9.0
    clearance: float = 1e-4
    hold: float = 0.0025
    capture: float = 0.02
    floor_capture: float = 0.02
    square_deg: float = 15.0
    square_move: float = 0.06
    parallel_deg: float = 20.0
    penetration_weight: float = 20.0
    contact_weight: float = 1.0
    floor_weight: float = 20.0
    contact_share: float = 0.2
    anchor_weight: float = 0.05
    rotation_anchor_weight: float = 0.05
    settle: bool = False
    iterations: int = 12
    joint_iterations: int = 15
    stages: int = 4
    stage_factor: float = 4.0
    depth_tolerance: float = 0.0005
    step: float = 0.01
    rounds: int = 5
    projection_iterations: int = 6
    keep: float = 0.004
    close_price: float = 0.1
    relax_move: float = 0.003
    relax_passes: int = 6
    clear_move: float = 0.02
    sample_spacing: float = 0.016
    physics: PhysicsConfig = field(default_factory=_static_judge)
    touching_joint_depth: float | None = 0.0

    def __post_init__(self) -> None:
        positive = ("max_translation", "max_rotation_deg", "wide_translation", "wide_rotation_deg",
                    "sample_spacing", "clearance", "hold",
                    "capture", "floor_capture", "step", "square_move")
        for name in positive:
            value = getattr(self, name)
            if not value > 0:
                raise ValueError(f"{name} must be positive, got {value}")
        if not self.clearance < self.keep < min(self.physics.contact_distance, self.capture):
            raise ValueError("expected clearance < keep < the contact distance and the capture distance")
        if self.relax_move < 0 or self.clear_move < 0:
            raise ValueError("relax_move and clear_move must not be negative")
        if self.wide_translation < self.max_translation or self.wide_rotation_deg < self.max_rotation_deg:
            raise ValueError("the wide bounds must be at least max_translation and max_rotation_deg")
        if self.relax_passes < 1:
            raise ValueError(f"relax_passes must be at least 1, got {self.relax_passes}")
        if not 0 <= self.square_deg < 45:
            raise ValueError(f"square_deg must be in [0, 45), got {self.square_deg}")
        if self.projection_iterations < 0 or self.close_price < 0:
            raise ValueError("projection_iterations and close_price must not be negative")
        if not self.clearance < self.hold < min(self.physics.contact_distance, self.capture):
            raise ValueError("expected clearance < hold < the contact distance and the capture distance")
        if self.rounds < 1:
            raise ValueError(f"rounds must be at least 1, got {self.rounds}")
        if self.touching_joint_depth is not None and self.touching_joint_depth < 0:
            raise ValueError(f"touching_joint_depth must not be negative, got {self.touching_joint_depth}")
        if self.iterations < 1 or self.joint_iterations < 0:
            raise ValueError("iterations must be at least 1 and joint_iterations at least 0")

    def judge_physics(self, parts_touch: bool) -> PhysicsConfig:
        """The judge's settings for an assembly whose parts are modelled touching or not."""
        if parts_touch and self.touching_joint_depth is not None:
            return replace(self.physics, joint_depth=self.touching_joint_depth)
        return self.physics

    def to_json(self) -> dict[str, Any]:
        """Plain JSON types (what the refine fingerprint records)."""
        out = asdict(self)
        out["physics"] = self.physics.to_json()
        return out
