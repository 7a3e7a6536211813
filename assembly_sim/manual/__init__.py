"""Instruction manuals: line-drawing step diagrams of assemblies (the model's second input).

- :func:`render_manual` / :class:`Manual`: the step diagrams, differences and new-part masks.
- :func:`render_parts`, :func:`render_parts_ids`, :func:`render_assembly`: line drawings of any posed
  parts (for reports and environments), with the per-pixel part map for highlighting.
- :func:`contact_sheet`: all steps of a manual in one picture.
"""

from assembly_sim.manual.contact_sheet import contact_sheet
from assembly_sim.manual.lines import LineStyle
from assembly_sim.manual.manual import Manual, render_manual
from assembly_sim.manual.render import (
    frame_camera,
    highlight,
    render_assembly,
    render_parts,
    render_parts_ids,
)

__all__ = [
    "LineStyle",
    "Manual",
    "contact_sheet",
    "frame_camera",
    "highlight",
    "render_assembly",
    "render_manual",
    "render_parts",
    "render_parts_ids",
]
