"""Physics-aware refinement: predicted poses moved a little until the assembly is physically plausible.

:func:`refine_poses` refines one assembly (:mod:`~assembly_sim.refine.refinement`), with the terms
of :mod:`~assembly_sim.refine.terms` minimised part by part (:mod:`~assembly_sim.refine.solver`);
settings are one :class:`RefineConfig`.
"""

from assembly_sim.refine.config import RefineConfig
from assembly_sim.refine.refinement import Refinement, refine_poses

__all__ = ["RefineConfig", "Refinement", "refine_poses"]
