"""The judge's typed answer: :class:`Verdict`, and the record P of DESIGN "File contracts".

Each field is one physics figure. Its metadata says where it goes:

- ``"record"``: written into ``results.jsonl`` as a key of P (the order of the fields is the
  order of the keys); ``"summary"`` says how summaries aggregate it (``"rate"`` for a bool,
  ``"mean"`` for a number, ``"count"`` for a list: the mean of its length);
- otherwise it is a *detail* (poses before and after settling, contact edges, ...), written to
  ``details.jsonl`` for the report.

A new check is one new field here and its computation in :mod:`~assembly_sim.physics.judge`;
record keys, summary and CSV columns, report columns and env ``info`` keys derive from these.
Kept free of PyBullet and FCL imports so readers of result files can use it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any


def _record(summary: str | None, doc: str, default: Any = None) -> Any:
    meta = {"record": True, "summary": summary, "doc": doc}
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
        "rate", "no new interpenetrating pair, connected, rooted and stable in the jointed mode", False)
    max_penetration_depth: float = _record("mean", "deepest reach of one surface into another", 0.0)
    max_overlap_fraction: float = _record("mean", "largest intersection volume / smaller part volume", 0.0)
    interpenetrating_pairs: list = _record(
        "count", "pairs [i, j] deeper than depth_threshold or overlapping more than overlap_threshold", [])
    new_interpenetrating_pairs: list = _record(
        "count", "interpenetrating pairs beyond the reference's own (the ground truth's pair plus the "
        "thresholds; judged alone: beyond the joint allowance)", [])
    connected: bool = _record("rate", "the contact graph is one component", False)
    rooted: bool = _record("rate", "every part reaches the floor through contacts", False)
    jointed_stable: bool | None = _record(
        "rate", "joints (face contacts, capacity by area) carry gravity and the service load")
    joint_utilisation: float | None = _record(
        "mean", "fraction of the joints' capacity the loads need (null: nothing balances them)")
    unsupported_parts: list = _record("count", "parts that no contact can hold", [])
    contact_area: float = _record("mean", "total face-contact area between parts", 0.0)
    welded_stable: bool | None = _record(
        "rate", "every contact a rigid joint, gravity only: the welded whole stands on the floor")
    free_stable: bool | None = _record("rate", "loose parts under gravity stay where they are")
    max_displacement: float | None = _record("mean", "free settling: farthest a part moved")
    mean_displacement: float | None = _record("mean", "free settling: mean distance moved")
    max_rotation_deg: float | None = _record("mean", "free settling: largest turn of a part (degrees)")
    displaced_parts: list = _record("count", "free settling: parts displaced", [])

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
    free_truncated: bool = _detail("fast mode stopped free settling at the first displaced part", False)

    def record(self) -> dict[str, Any]:
        """The record P: the record fields as plain JSON types."""
        return {f.name: _jsonable(getattr(self, f.name)) for f in fields(self) if f.metadata["record"]}

    def details(self) -> dict[str, Any]:
        """The detail fields as plain JSON types."""
        return {f.name: _jsonable(getattr(self, f.name)) for f in fields(self) if not f.metadata["record"]}

    def overlap_of(self, i: int, j: int) -> tuple[float, float]:
        """``(depth, overlap fraction)`` of the pair ``(i, j)`` (zeros when they do not overlap)."""
        key = (min(i, j), max(i, j))
        for a, b, depth, fraction in self.overlaps:
            if (a, b) == key:
                return float(depth), float(fraction)
        return 0.0, 0.0


RECORD_KEYS = tuple(f.name for f in fields(Verdict) if f.metadata["record"])
"""The keys of the record P, in order."""
SUMMARY_KINDS = {f.name: f.metadata["summary"] for f in fields(Verdict) if f.metadata["record"]}
"""How summaries aggregate each record key: ``"rate"``, ``"mean"`` or ``"count"``."""
KEY_DOCS = {f.name: f.metadata["doc"] for f in fields(Verdict)}
"""One line per field saying what it measures (the report's column help)."""


def _jsonable(value: Any) -> Any:
    if isinstance(value, bool) or value is None or isinstance(value, str | int):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if hasattr(value, "tolist"):
        return _jsonable(value.tolist())
    if hasattr(value, "item"):
        return _jsonable(value.item())
    raise TypeError(f"cannot store {type(value).__name__} in a physics record")
