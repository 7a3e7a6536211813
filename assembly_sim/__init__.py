"""assembly-sim: a physics-validated simulator for manual-guided 3D part assembly.

Import stays light (no torch): the data model, datasets, manuals, physics and evaluation live in
subpackages imported on demand.
"""

from assembly_sim.assembly import Assembly, Part, build_assembly
from assembly_sim.errors import UserError

__all__ = ["Assembly", "Part", "UserError", "build_assembly"]
__version__ = "0.1.0"
