"""The judge's typed answer: :class:`Verdict`, and the record P of DESIGN "File contracts".

Each field is one physics figure. Record fields (``_record``) are written into ``results.jsonl``
as the keys of P (in field order); their metadata says how summaries aggregate them (a bool as a
rate, a number as a mean, a list of parts or pairs as the rate of assemblies where it is not
empty), their title, and whether they are columns of the summary table, of the per-assembly table,
or parts the report draws in red. Detail fields (``_detail``: poses before and after settling,
contact edges, ...) go to ``details.jsonl`` for the report.

A new check is one new field here and its computation in :mod:`~assembly_sim.physics.judge`;
record keys, summary and CSV columns, report columns and env ``info`` keys derive from these.
Kept free of PyBullet and FCL imports so readers of result files can use it.
"""

from __future__ import annotations

import typing
from dataclasses import Field, dataclass, field, fields
from typing import Any

from assembly_sim.jsonable import jsonable


def _record(doc: str, default: Any = None, *, title: str, table: bool = False, column: bool = False,
            lists: str | None = None, rate: str | None = None, offending: str | None = None) -> Any:
    """A record field. ``title``: its short name in tables; ``table``: a column of the summary
    table; ``column``: a column of the per-assembly table; ``lists``: ``"pairs"`` or ``"parts"``
    for a list of part index pairs or of part indices, summarised by ``rate`` (the fraction of
    assemblies where it is not empty); ``offending``: the report draws its parts in red, saying
    this."""
    meta = {"record": True, "doc": doc, "title": title, "table": table, "column": column,
            "lists": lists, "rate": rate, "offending": offending}
    if isinstance(default, list):
        return field(default_factory=list, metadata=meta)
    return field(default=default, metadata=meta)


def _detail(doc: str, default: Any = None) -> Any:
    meta = {"record": False, "doc": doc}
    if isinstance(default, list):
        return field(default_factory=list, metadata=meta)
    return field(default=default, metadata=meta)


@dataclass
class Verdict:
    """Physics judgement of one posed assembly (see :class:`~assembly_sim.physics.judge.Judge`)."""

    plausible: bool = _record(
        "no new interpenetrating pair, connected, rooted and stable in the jointed mode", False,
        title="plausible", table=True, column=True)
    new_interpenetrating_pairs: list = _record(
        "interpenetrating pairs beyond the reference's own (the ground truth's pair plus the "
        "thresholds; judged alone: beyond the joint allowance)", [],
        title="new interpenetration", table=True, column=True, lists="pairs", rate="new_interpenetrating",
        offending="new interpenetration")
    interpenetrating_pairs: list = _record(
        "pairs [i, j] deeper than depth_threshold or overlapping more than overlap_threshold", [],
        title="interpenetrating", table=True, column=True, lists="pairs", rate="interpenetrating")
    max_penetration_depth: float = _record(
        "deepest reach of one surface into another", 0.0, title="max depth", table=True, column=True)
    max_overlap_fraction: float = _record(
        "largest intersection volume / smaller part volume", 0.0, title="max overlap")
    connected: bool = _record("the contact graph is one component", False, title="connected", table=True)
    rooted: bool = _record("every part reaches the floor through contacts", False, title="rooted", table=True)
    jointed_stable: bool | None = _record(
        "joints (face contacts, capacity by area) carry gravity and the service load",
        title="jointed stable", table=True, column=True)
    joint_utilisation: float | None = _record(
        "largest fraction of a joint's capacity the balancing forces use (null: none balance)",
        title="joint utilisation")
    unsupported_parts: list = _record(
        "parts that no contact can hold", [], title="unsupported", lists="parts", rate="unsupported",
        offending="held by nothing")
    contact_area: float = _record("total face-contact area between parts", 0.0, title="contact area")
    welded_stable: bool | None = _record(
        "every contact a rigid joint, gravity only: the welded whole stands on the floor",
        title="welded stable", table=True, column=True)
    free_stable: bool | None = _record(
        "loose parts under gravity stay where they are", title="free stable", table=True, column=True)
    max_displacement: float | None = _record(
        "free settling: farthest a part moved", title="max displacement", column=True)
    mean_displacement: float | None = _record("free settling: mean distance moved", title="mean displacement")
    max_rotation_deg: float | None = _record(
        "free settling: largest turn of a part (degrees)", title="max rotation")
    displaced_parts: list = _record(
        "free settling: parts displaced", [], title="displaced", lists="parts", rate="displaced")
    free_truncated: bool = _record(
        "free settling stopped at its first displaced part (the verdict was known): the displacement "
        "figures are lower bounds", False, title="free truncated")

    overlaps: list = _detail("[[i, j, depth, overlap fraction], ...] pairs reaching into each other", [])
    contact_edges: list = _detail("[[i, j], ...] parts whose surfaces are within the contact distance", [])
    face_contacts: list = _detail("[[i, j, area], ...] face contacts (the joints)", [])
    ground_parts: list = _detail("parts touching the floor", [])
    unrooted_parts: list = _detail("parts with no path to the floor", [])
    lowered_by: float = _detail("how far the assembly was moved down to stand on the floor", 0.0)
    start_poses: list = _detail("(N, 7) poses after lowering", [])
    final_poses_free: list = _detail("(N, 7) poses after free settling", [])
    welded_components: list = _detail("part groups that every contact welds into one body each", [])
    exploded: bool = _detail("free settling blew up (NaN, ejection)", False)
    settle_steps_free: int = _detail("time steps of free settling", 0)

    def record(self) -> dict[str, Any]:
        """The record P: the record fields as plain JSON types."""
        return {f.name: jsonable(getattr(self, f.name)) for f in fields(self) if f.metadata["record"]}

    def details(self) -> dict[str, Any]:
        """The detail fields as plain JSON types."""
        return {f.name: jsonable(getattr(self, f.name)) for f in fields(self) if not f.metadata["record"]}

    def overlap_of(self, i: int, j: int) -> tuple[float, float]:
        """``(depth, overlap fraction)`` of the pair ``(i, j)`` (zeros when they do not overlap)."""
        key = (min(i, j), max(i, j))
        for a, b, depth, fraction in self.overlaps:
            if (a, b) == key:
                return float(depth), float(fraction)
        return 0.0, 0.0


def _summary_kind(f: Field) -> str:
    hint = typing.get_type_hints(Verdict)[f.name]
    if f.metadata["lists"]:
        return "count"
    return "rate" if bool in (typing.get_args(hint) or (hint,)) else "mean"


RECORD_FIELDS = {
    f.name: {**f.metadata, "summary": _summary_kind(f)} for f in fields(Verdict) if f.metadata["record"]
}
"""Per record key (in order) its metadata: ``doc``, ``title``, ``summary`` (``"rate"``,
``"mean"`` or ``"count"``), ``table``, ``column``, ``lists``, ``rate``, ``offending``."""
RECORD_KEYS = tuple(RECORD_FIELDS)
"""The keys of the record P, in order."""
SUMMARY_KINDS = {k: m["summary"] for k, m in RECORD_FIELDS.items()}
"""How summaries aggregate each record key: ``"rate"``, ``"mean"`` or ``"count"``."""
KEY_DOCS = {f.name: f.metadata["doc"] for f in fields(Verdict)}
"""One line per field saying what it measures (the report's column help)."""
