"""A part's collision shape: its convex hulls and everything derived from them, computed once.

Every physics query takes ``hulls_per_part`` (per part a list of convex hulls ``(V (k, 3) float64,
F (m, 3) int64)`` in the part's canonical frame). :func:`part_shape` turns one such list into a
:class:`PartShape` holding the derived data the queries need (FCL geometries, hull AABBs,
half-spaces and separating axes, mass properties at density 600 kg/m^3, the OBJ text PyBullet
loads). Shapes are memoised per process by a content hash of the hull arrays, so equal geometry
(legs, slats) and repeated calls cost one hash.
"""

from __future__ import annotations

import hashlib
import os
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path

import fcl
import numpy as np
import trimesh
from scipy.spatial import ConvexHull, QhullError

from assembly_sim import atomic_io
from assembly_sim.physics.separating_axis import HullAxes, hull_axes
from assembly_sim.pose import matrix_to_quat

Hull = tuple[np.ndarray, np.ndarray]
DENSITY = 600.0
_MEMO_SIZE = 4096


def hulls_key(hulls: list[Hull]) -> str:
    """Content hash of a list of hulls (vertex and face bytes, in order)."""
    h = hashlib.blake2b(digest_size=16)
    for v, f in hulls:
        v = np.ascontiguousarray(v, dtype=np.float64)
        f = np.ascontiguousarray(f, dtype=np.int64)
        h.update(np.array(v.shape + f.shape, dtype=np.int64).tobytes())
        h.update(v.tobytes())
        h.update(f.tobytes())
    return h.hexdigest()


def clean_hull(points: np.ndarray) -> Hull | None:
    """The convex hull of ``points`` ``(k, 3)`` with outward-wound faces, or None if it has no volume."""
    points = np.asarray(points, dtype=np.float64)
    if len(points) < 4 or not np.all(np.isfinite(points)):
        return None
    try:
        mesh = trimesh.convex.convex_hull(points)
    except (QhullError, ValueError):
        return None
    if len(mesh.faces) < 4 or not mesh.volume > 1e-12:
        return None
    return np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64)


def obj_text(hulls: list[Hull]) -> str:
    """Wavefront OBJ with one ``o`` group per hull: PyBullet makes each group one convex child."""
    lines: list[str] = []
    base = 1
    for k, (v, f) in enumerate(hulls):
        lines.append(f"o hull_{k}")
        lines.extend(f"v {x:.17g} {y:.17g} {z:.17g}" for x, y, z in np.asarray(v, dtype=np.float64))
        lines.extend(f"f {a + base} {b + base} {c + base}" for a, b, c in np.asarray(f, dtype=np.int64))
        base += len(v)
    return "\n".join(lines) + "\n"


@dataclass
class PartShape:
    """Derived collision data of one part, in its canonical frame.

    Attributes:
        key: content hash of the hulls.
        hulls: the convex hulls ``[(V (k, 3), F (m, 3)), ...]``.
        volume: total hull volume (m^3).
        mass: ``volume * DENSITY`` (kg).
        com: ``(3,)`` centre of mass.
        inertia: ``(3, 3)`` inertia tensor about ``com`` (kg m^2).
        hull_lo, hull_hi: ``(H, 3)`` canonical AABB corners per hull.
        hull_volumes: ``(H,)`` volume per hull.
        geoms: one ``fcl.Convex`` per hull.
        stacked: ``(sum k, 3)`` all hull vertices stacked, hull ``h`` starting at ``starts[h]``.
        starts: ``(H,)`` first row of each hull in ``stacked``.
        principal_pose: ``(7,)`` the inertial frame (origin ``com``, axes the principal axes of
            inertia) as a pose in the canonical frame.
        principal_moments: ``(3,)`` principal moments of inertia (kg m^2) along those axes.
    """

    key: str
    hulls: list[Hull]
    volume: float
    mass: float
    com: np.ndarray
    inertia: np.ndarray
    hull_lo: np.ndarray
    hull_hi: np.ndarray
    hull_volumes: np.ndarray
    geoms: list
    stacked: np.ndarray
    starts: np.ndarray
    principal_pose: np.ndarray
    principal_moments: np.ndarray
    _equations: list[np.ndarray] | None = field(default=None, repr=False)
    _axes: list[HullAxes] | None = field(default=None, repr=False)
    _obj_checked: set[str] = field(default_factory=set, repr=False)

    @property
    def n_hulls(self) -> int:
        """Number of convex hulls H."""
        return len(self.hulls)

    @property
    def lo(self) -> np.ndarray:
        """``(3,)`` canonical AABB minimum over all hulls."""
        return self.hull_lo.min(axis=0)

    @property
    def hi(self) -> np.ndarray:
        """``(3,)`` canonical AABB maximum over all hulls."""
        return self.hull_hi.max(axis=0)

    def equations(self, k: int) -> np.ndarray:
        """``(m, 4)`` outward half-spaces ``n . x + d <= 0`` of hull ``k`` (canonical frame)."""
        if self._equations is None:
            self._equations = [_hull_equations(v) for v, _ in self.hulls]
        return self._equations[k]

    def axes(self, k: int) -> HullAxes:
        """Candidate separating axes of hull ``k`` (canonical frame), for its penetration depth."""
        if self._axes is None:
            self._axes = [hull_axes(v) for v, _ in self.hulls]
        return self._axes[k]

    def obj_path(self, obj_dir: str | Path) -> Path:
        """Path of this shape's OBJ in ``obj_dir``, (re)written atomically if missing or different.

        The file is named by the content hash, so several processes writing it write the same
        bytes; it is verified once per process, so a damaged file is repaired, never trusted.
        """
        path = Path(obj_dir) / f"{self.key}.obj"
        if str(path) in self._obj_checked:
            return path
        text = obj_text(self.hulls).encode("ascii")
        try:
            ok = path.read_bytes() == text
        except OSError:
            ok = False
        if not ok:
            atomic_io.write_bytes(path, text)
        self._obj_checked.add(str(path))
        return path


def _hull_equations(v: np.ndarray) -> np.ndarray:
    try:
        return ConvexHull(v).equations
    except QhullError:
        return ConvexHull(v, qhull_options="QJ").equations


def _convex(v: np.ndarray, f: np.ndarray) -> fcl.Convex:
    flat = np.hstack([np.full((len(f), 1), 3, dtype=np.int64), f]).astype(np.int32).ravel()
    return fcl.Convex(np.ascontiguousarray(v, dtype=np.float64), len(f), flat)


def principal_frame(inertia: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Principal moments ``(3,)`` and axes ``(3, 3)`` (columns, a proper rotation) of an inertia tensor."""
    moments, axes = np.linalg.eigh(0.5 * (inertia + inertia.T))
    if np.linalg.det(axes) < 0:
        axes[:, 2] = -axes[:, 2]
    return np.maximum(moments, 1e-12), axes


def _mass_properties(hulls: list[Hull]) -> tuple[np.ndarray, float, np.ndarray, np.ndarray]:
    """Per-hull volumes, total mass, centre of mass and inertia about it (density DENSITY)."""
    vols, coms, inertias = [], [], []
    for v, f in hulls:
        mesh = trimesh.Trimesh(v, f, process=False)
        mp = mesh.mass_properties  # unit density: inertia is per unit density, about the hull's own com
        vol = abs(float(mp["volume"]))
        vols.append(vol)
        coms.append(np.asarray(mp["center_mass"], dtype=np.float64))
        inertias.append(np.asarray(mp["inertia"], dtype=np.float64) * np.sign(mp["volume"]))
    vols_a = np.array(vols)
    total = float(vols_a.sum())
    com = (vols_a[:, None] * np.array(coms)).sum(axis=0) / total
    inertia = np.zeros((3, 3))
    for vol, c, ine in zip(vols, coms, inertias, strict=True):
        d = c - com
        inertia += ine + vol * (d @ d * np.eye(3) - np.outer(d, d))
    return vols_a, total * DENSITY, com, inertia * DENSITY


_MEMO: OrderedDict[str, PartShape] = OrderedDict()
_MEMO_PID = os.getpid()


def part_shape(hulls: list[Hull]) -> PartShape:
    """The (memoised) :class:`PartShape` of one part's hull list."""
    global _MEMO_PID
    if _MEMO_PID != os.getpid():  # forked worker: FCL objects must not be shared across processes
        _MEMO.clear()
        _MEMO_PID = os.getpid()
    key = hulls_key(hulls)
    shape = _MEMO.get(key)
    if shape is not None:
        _MEMO.move_to_end(key)
        return shape
    if not hulls:
        raise ValueError("a part needs at least one convex hull")
    hulls = [(np.asarray(v, dtype=np.float64), np.asarray(f, dtype=np.int64)) for v, f in hulls]
    vols, mass, com, inertia = _mass_properties(hulls)
    moments, axes = principal_frame(inertia)
    shape = PartShape(
        key=key,
        hulls=hulls,
        volume=float(vols.sum()),
        mass=mass,
        com=com,
        inertia=inertia,
        hull_lo=np.array([v.min(axis=0) for v, _ in hulls]),
        hull_hi=np.array([v.max(axis=0) for v, _ in hulls]),
        hull_volumes=vols,
        geoms=[_convex(v, f) for v, f in hulls],
        stacked=np.concatenate([v for v, _ in hulls]),
        starts=np.cumsum([0] + [len(v) for v, _ in hulls[:-1]]).astype(np.int64),
        principal_pose=np.concatenate([com, matrix_to_quat(axes)]),
        principal_moments=moments,
    )
    _MEMO[key] = shape
    if len(_MEMO) > _MEMO_SIZE:
        _MEMO.popitem(last=False)
    return shape


def part_shapes(hulls_per_part: list[list[Hull]]) -> list[PartShape]:
    """:func:`part_shape` for every part."""
    return [part_shape(h) for h in hulls_per_part]
