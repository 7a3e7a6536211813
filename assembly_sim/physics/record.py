"""The physics record P of DESIGN.md "File contracts": its keys, in order.

Kept apart from :mod:`~assembly_sim.physics.judge` so readers of result files need not import
PyBullet.
"""

RECORD_KEYS = (
    "max_penetration_depth",
    "max_overlap_fraction",
    "interpenetrating_pairs",
    "connected",
    "rooted",
    "welded_stable",
    "free_stable",
    "max_displacement",
    "mean_displacement",
    "max_rotation_deg",
    "displaced_parts",
)
