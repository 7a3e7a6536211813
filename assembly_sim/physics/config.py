"""Every physics setting in one object: what the judge, the scene and the env are built from.

:class:`PhysicsConfig` is recorded in each evaluation's ``run.json`` and in its fingerprint, so a
result always says which settings produced it, and a resume with other settings is refused.
Lengths are relative to the shape (its bounding-box diagonal is 1, DESIGN "Conventions").
Kept free of PyBullet and FCL imports so readers of result files can use it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from typing import Any

MODES = ("jointed", "welded", "free")
GRAVITY = 9.81
# Measured on the 63 real IKEA parts that are not near-convex: CoACD's defaults (threshold 0.05,
# 150 MCTS iterations) take 4-13 s a part for hulls free settling does not need; these take a
# median 2 s for a median 3 hulls. Fixed seed: CoACD is deterministic for a given seed.
COACD_DEFAULTS: dict[str, Any] = {
    "threshold": 0.1,
    "max_convex_hull": 16,
    "preprocess_mode": "auto",
    "resolution": 1000,
    "mcts_nodes": 10,
    "mcts_iterations": 50,
    "mcts_max_depth": 2,
    "merge": True,
    "seed": 0,
}


@dataclass(frozen=True)
class PhysicsConfig:
    """Physics settings (DESIGN "Physics validation").

    Attributes:
        depth_threshold: a pair interpenetrates when one surface reaches deeper into the other.
        overlap_threshold: ... or when their intersection exceeds this fraction of the smaller part.
        joint_depth: an assembly judged without a ground truth: a pair reaching into each other
            no deeper than this is a joint of the product (a dowel in its hole, a tenon in its
            mortise, a panel in its groove, whatever their volume): real products join parts
            this way by at most about 2 cm on a 1 m piece of furniture.
        contact_distance: surfaces closer than this are in contact.
        ground_distance: a part lower than this touches the floor.
        joint_strength: jointed mode: capacity of a joint per unit of face-contact area (Pa).
            1e5 Pa holds 10 kg per 10 cm^2 of joint, about a tenth of what a glued or screwed
            wood joint of that size holds: a margin for joints the meshes show smaller than
            they are, while a joint with next to no face contact still holds next to nothing.
        service_load: jointed mode: load on the upward surfaces, in units of the assembly's
            own weight (a person on a seat, books on a shelf).
        friction: Coulomb coefficient of every contact (statics and simulation).
        modes: the stability modes to run; ``"jointed"`` decides ``plausible``.
        settle_seconds: longest simulated time of each settling run.
        time_step: simulation time step (s).
        solver_iterations: PyBullet constraint solver iterations per step.
        cone_friction: PyBullet's exact friction cone instead of its pyramid approximation.
        displacement_threshold: a settled part moved farther than this is displaced.
        rotation_threshold_deg: ... or turned by more than this.
        near_convex: collision hulls: a part whose surface lies within this fraction of its
            diagonal from its convex hull's boundary is its own hull (252 of 260 real parts).
        max_piece_hulls: ... a part of at most this many near-convex pieces gets a hull each.
        coacd: CoACD parameters for the other parts (``COACD_DEFAULTS``).
        settle_to_end: free settling runs its whole time even once a part is displaced
            (complete displacement figures). By default it stops at the first displaced part:
            the verdict is known then, the displacement figures of an unstable run are lower
            bounds (the record says so: ``free_truncated``), and the judge is 5-10x faster.
    """

    depth_threshold: float = 0.005
    overlap_threshold: float = 0.01
    joint_depth: float = 0.02
    contact_distance: float = 0.005
    ground_distance: float = 0.005
    joint_strength: float = 1e5
    service_load: float = 1.0
    friction: float = 0.6
    modes: tuple[str, ...] = MODES
    settle_seconds: float = 2.0
    time_step: float = 1.0 / 240.0
    solver_iterations: int = 50
    cone_friction: bool = False
    displacement_threshold: float = 0.02
    rotation_threshold_deg: float = 5.0
    near_convex: float = 0.04
    max_piece_hulls: int = 128
    coacd: dict[str, Any] = field(default_factory=lambda: dict(COACD_DEFAULTS))
    settle_to_end: bool = False

    def __post_init__(self) -> None:
        unknown = [m for m in self.modes if m not in MODES]
        if unknown:
            raise ValueError(f"unknown physics modes {unknown}; choose from {list(MODES)}")
        object.__setattr__(self, "modes", tuple(self.modes))

    def interpenetrates(self, depth: float, fraction: float) -> bool:
        """Whether a pair reaching ``depth`` into each other, overlapping by ``fraction`` of the
        smaller part's volume, interpenetrates (deeper than ``depth_threshold`` or overlapping
        more than ``overlap_threshold``)."""
        return depth > self.depth_threshold or fraction > self.overlap_threshold

    def to_json(self) -> dict[str, Any]:
        """Plain JSON types (the form recorded in ``run.json``)."""
        out = asdict(self)
        out["modes"] = list(self.modes)
        return out

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> PhysicsConfig:
        """Inverse of :meth:`to_json`; unknown keys raise ``ValueError``."""
        names = {f.name for f in fields(cls)}
        extra = sorted(set(data) - names)
        if extra:
            raise ValueError(f"unknown physics settings {extra}")
        return cls(**{k: (tuple(v) if k == "modes" else v) for k, v in data.items()})
