"""The physics judge: one object, built from a :class:`~assembly_sim.physics.config.PhysicsConfig`,
that turns a posed assembly into a :class:`~assembly_sim.physics.verdict.Verdict`.

What it does, in order (DESIGN "Physics validation"):

1. lowers the posed assembly as a whole so its lowest surface point is on the floor z = 0;
2. measures every pair of part surfaces (:mod:`~assembly_sim.physics.surface_query`):
   penetration depth, overlap volume, contact and face-contact area, floor contact;
3. interpenetration: a pair deeper than ``depth_threshold`` or overlapping more than
   ``overlap_threshold``; it is *new* unless the reference explains it: the ground truth's own
   pair of the same parts overlapping as much, within those thresholds (a dowel in its hole);
   the ground truth's own pairs are the product's joints; an assembly judged without a
   reference has its pairs explained when they reach no deeper than ``joint_depth``;
4. the contact graph: connected, rooted;
5. jointed stability by static equilibrium (:mod:`~assembly_sim.physics.statics`): joints of
   limited strength, gravity and the service load;
6. welded stability: every contact a rigid joint, gravity only, so each welded component is one
   rigid body, standing when its centre of mass lies over its footprint (exact, no simulation);
   a new interpenetration is no joint: it is neither welded nor holds in the jointed mode;
7. free settling in PyBullet on the collision hulls (loose parts, when that mode is asked for);
8. ``plausible``: no new interpenetrating pair, connected, rooted, jointed-stable.

The surfaces come from the parts' own meshes (memoised per process), the hulls from a
:class:`~assembly_sim.physics.collision.HullCache`; one PyBullet client serves every settling run.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from assembly_sim import pose as P
from assembly_sim.physics.config import GRAVITY, PhysicsConfig
from assembly_sim.physics.contact import components
from assembly_sim.physics.shape import DENSITY, Hull, part_shapes
from assembly_sim.physics.statics import static_equilibrium
from assembly_sim.physics.surface import PartSurface, part_surface
from assembly_sim.physics.surface_query import PARALLEL_COS, PairCache, SurfaceQuery, surface_query
from assembly_sim.physics.verdict import Verdict

if TYPE_CHECKING:
    from assembly_sim.assembly import Assembly
    from assembly_sim.physics.collision import HullCache
    from assembly_sim.physics.scene import PhysicsScene


def assembly_surfaces(assembly: Assembly) -> list[PartSurface]:
    """The surface of every part of ``assembly`` (memoised)."""
    return [part_surface(p.vertices, p.faces) for p in assembly.parts]


class Judge:
    """Judges posed assemblies physically.

    Args:
        config: the physics settings (default :class:`PhysicsConfig`).
        cache: hull cache for free settling (default: one of ``config``'s hull settings at the
            default root).
        scene: a :class:`~assembly_sim.physics.scene.PhysicsScene` to settle in (default: one of
            its own, created when first needed; :meth:`close` closes it).
    """

    def __init__(
        self,
        config: PhysicsConfig | None = None,
        cache: HullCache | None = None,
        scene: PhysicsScene | None = None,
    ) -> None:
        self.config = config or PhysicsConfig()
        self._cache = cache
        self._scene = scene
        self._own_scene = scene is None

    @property
    def simulates(self) -> bool:
        """Whether the free mode (simulated settling, on collision hulls) is asked for."""
        return "free" in self.config.modes

    @property
    def cache(self) -> HullCache:
        """The hull cache (created on first use)."""
        if self._cache is None:
            from assembly_sim.physics.collision import HullCache

            self._cache = HullCache.for_config(self.config)
        return self._cache

    @property
    def scene(self) -> PhysicsScene:
        """The PyBullet scene settling runs use (created on first use)."""
        if self._scene is None:
            from assembly_sim.physics.scene import PhysicsScene

            self._scene = PhysicsScene(self.cache.obj_dir, config=self.config)
        return self._scene

    def close(self) -> None:
        """Close the scene this judge created."""
        if self._own_scene and self._scene is not None:
            self._scene.close()
            self._scene = None

    def __call__(
        self, assembly: Assembly, poses: np.ndarray | None = None, reference: Verdict | None = None
    ) -> Verdict:
        """The verdict on ``assembly`` posed by ``poses`` ``(N, 7)`` (default: its ground truth).

        ``reference``: the verdict on the ground truth of the same assembly; its own overlaps
        are not new interpenetrations of ``poses``. The ground truth is its own reference: its
        overlaps are the product's joints (reported, never new).
        """
        hulls = self.cache.assembly_hulls(assembly) if self.simulates else None
        if poses is None:
            return self.judge_parts(assembly_surfaces(assembly), assembly.poses, hulls, own_reference=True)
        return self.judge_parts(assembly_surfaces(assembly), poses, hulls, reference)

    def judge_parts(
        self,
        surfaces: list[PartSurface],
        poses: np.ndarray,
        hulls: list[list[Hull]] | None = None,
        reference: Verdict | None = None,
        indices: list[int] | None = None,
        own_reference: bool = False,
        screen: Callable[[Verdict], bool] | None = None,
        cache: PairCache | None = None,
    ) -> Verdict | None:
        """The verdict on the parts ``indices`` (default all) given by their surfaces and hulls.

        Args:
            surfaces: per part its :class:`PartSurface` (canonical frame).
            poses: ``(N, 7)`` world poses (wxyz); unit quaternions within ``pose.UNIT_TOLERANCE``.
            hulls: per part its collision hulls (needed by the settling modes).
            reference: verdict on the ground truth (same part indices).
            indices: the parts present (an env's placed parts); others are ignored.
            own_reference: these are the ground-truth poses: no overlap is new.
            screen: asked after the overlaps and the contact graph (steps 1 to 4), before the
                stability checks, whether the verdict is still wanted; when it answers False
                the judge stops there and returns None (a caller rejecting poses on their
                overlaps need not pay for the statics).
            cache: pairs measured by earlier verdicts on the same ``surfaces``
                (:class:`~assembly_sim.physics.surface_query.PairCache`): a caller trying one
                part at several poses measures the other parts' pairs once.
        """
        cfg = self.config
        n = len(surfaces)
        poses = np.asarray(poses, dtype=np.float64)
        problem = P.validate_poses(poses, n)
        if problem:
            raise ValueError(problem)
        poses = np.concatenate([poses[:, :3], P.normalize_quat(poses[:, 3:])], axis=1)
        idx = sorted(int(i) for i in (range(n) if indices is None else indices))
        lowered = poses.copy()
        lowest = min(float((surfaces[i].vertices @ P.quat_to_matrix(poses[i, 3:])[2]).min() + poses[i, 2])
                     for i in idx)
        lowered[:, 2] -= lowest
        query = surface_query(surfaces, lowered, idx, cfg.contact_distance, cfg.ground_distance, cache=cache)
        v = Verdict(lowered_by=float(lowest), start_poses=lowered.tolist())
        self._interpenetration(v, query, reference, own_reference)
        self._contacts(v, query)
        if screen is not None and not screen(v):
            return None
        self._statics(v, surfaces, lowered, query, idx)
        if self.simulates:
            if hulls is None:
                raise ValueError("the free mode needs the parts' collision hulls")
            self._settle(v, hulls, poses, idx)
        v.plausible = bool(
            not v.new_interpenetrating_pairs and v.connected and v.rooted and v.jointed_stable is not False
            and "jointed" in cfg.modes
        )
        return v

    def _interpenetration(
        self, v: Verdict, query: SurfaceQuery, reference: Verdict | None, own_reference: bool
    ) -> None:
        cfg = self.config
        for (i, j), g in sorted(query.pairs.items()):
            if g.depth <= 0.0 and g.overlap_fraction <= 0.0:
                continue
            v.overlaps.append([i, j, g.depth, g.overlap_fraction])
            if not cfg.interpenetrates(g.depth, g.overlap_fraction):
                continue
            v.interpenetrating_pairs.append([i, j])
            if own_reference:
                new = False
            elif reference is not None:
                ref_depth, ref_fraction = reference.overlap_of(i, j)
                new = (g.depth > ref_depth + cfg.depth_threshold
                       or g.overlap_fraction > ref_fraction + cfg.overlap_threshold)
            else:
                new = g.depth > cfg.joint_depth
            if new:
                v.new_interpenetrating_pairs.append([i, j])
        v.max_penetration_depth = max((o[2] for o in v.overlaps), default=0.0)
        v.max_overlap_fraction = max((o[3] for o in v.overlaps), default=0.0)

    def _contacts(self, v: Verdict, query: SurfaceQuery) -> None:
        cfg = self.config
        edges = sorted(query.pairs)
        v.contact_edges = [list(e) for e in edges]
        bad = _pairs(v.new_interpenetrating_pairs)  # an impossible overlap is no joint
        v.face_contacts = [[i, j, g.contact_area] for (i, j), g in sorted(query.pairs.items())
                           if g.contact_area > 0 and (i, j) not in bad]
        v.contact_area = float(sum(c[2] for c in v.face_contacts))
        v.ground_parts = [i for i in query.indices if query.lowest_z[i] <= cfg.ground_distance]
        comps = components(list(query.indices), edges)
        grounded = set(v.ground_parts)
        v.unrooted_parts = sorted(k for c in comps if not grounded.intersection(c) for k in c)
        v.connected = len(comps) <= 1
        v.rooted = not v.unrooted_parts

    def _statics(
        self, v: Verdict, surfaces: list[PartSurface], poses: np.ndarray, query: SurfaceQuery, idx: list[int]
    ) -> None:
        """Jointed stability (an LP) and welded stability (centres of mass over footprints)."""
        cfg = self.config
        n = len(surfaces)
        masses, coms = np.zeros(n), np.zeros((n, 3))
        for i in idx:
            rot = P.quat_to_matrix(poses[i, 3:])
            masses[i] = DENSITY * surfaces[i].volume
            coms[i] = rot @ surfaces[i].com + poses[i, :3]
        bad = _pairs(v.new_interpenetrating_pairs)
        contacts = {pair: g.patch_i for pair, g in query.pairs.items()
                    if g.patch_i is not None and pair not in bad}
        if "jointed" in cfg.modes:
            up_area, up_point = np.zeros(n), coms.copy()
            for i in idx:
                rot = P.quat_to_matrix(poses[i, 3:])
                up_area[i], up_point[i] = _upward_surface(surfaces[i], rot, poses[i, :3],
                                                          cfg.contact_distance)
            loads = np.zeros(n)
            if up_area.sum() > 0:
                loads = cfg.service_load * float(masses[idx].sum() * GRAVITY) * up_area / up_area.sum()
            res = static_equilibrium(masses, coms, loads, up_point, contacts, query.ground, idx,
                                     cfg.friction, cfg.joint_strength)
            v.jointed_stable = res.stable
            v.joint_utilisation = res.utilisation
            v.unsupported_parts = res.unsupported
        if "welded" in cfg.modes:
            # Every contact rigid: each welded component is one rigid body on a flat floor under
            # gravity, which stands exactly when its centre of mass lies over its footprint.
            v.welded_components = components(idx, sorted(contacts))
            v.welded_stable = all(
                _stands(masses[c], coms[c], [query.ground[i].support_points for i in c if i in query.ground])
                for c in v.welded_components
            )

    def _settle(self, v: Verdict, hulls: list[list[Hull]], poses: np.ndarray, idx: list[int]) -> None:
        from assembly_sim.physics.stability import lower_to_ground, settle

        cfg = self.config
        # The simulation's assembly stands on its hulls' lowest point (CoACD grows a part a little,
        # so lowered by the surface it would start pushed up by the floor).
        start = lower_to_ground(part_shapes(hulls), poses, idx)
        kw = dict(seconds=cfg.settle_seconds, indices=idx, scene=self.scene,
                  stop_when_displaced=not cfg.settle_to_end,
                  displacement_threshold=cfg.displacement_threshold,
                  rotation_threshold_deg=cfg.rotation_threshold_deg)
        if "free" in cfg.modes:
            free = settle(hulls, start, "free", **kw)
            v.free_stable = free.stable
            v.exploded = free.exploded
            v.max_displacement = float(free.displacement[idx].max())
            v.mean_displacement = float(free.displacement[idx].mean())
            v.max_rotation_deg = float(free.rotation_deg[idx].max())
            v.displaced_parts = free.displaced_parts
            v.final_poses_free = free.final_poses.tolist()
            v.settle_steps_free = free.steps
            v.free_truncated = bool(not cfg.settle_to_end and not free.stable)


UPWARD_SAMPLES = 500


def _stands(masses: np.ndarray, coms: np.ndarray, footprint: list[np.ndarray]) -> bool:
    """Whether a rigid body of parts (``masses`` ``(k,)``, ``coms`` ``(k, 3)``) resting on the floor
    at the points ``footprint`` has its centre of mass strictly over their convex hull."""
    if not footprint:
        return False
    from scipy.spatial import ConvexHull, QhullError

    pts = np.concatenate(footprint)[:, :2]
    com = (masses[:, None] * coms).sum(axis=0)[:2] / max(float(masses.sum()), 1e-30)
    try:
        hull = ConvexHull(pts)
    except (QhullError, ValueError):  # a point or a line: no area to stand on
        return False
    return bool(np.all(hull.equations[:, :2] @ com + hull.equations[:, 2] < -1e-9))


def _pairs(pairs: list) -> set[tuple[int, int]]:
    return {(int(p[0]), int(p[1])) for p in pairs}


def _upward_surface(s: PartSurface, rot: np.ndarray, t: np.ndarray, eps: float) -> tuple[float, np.ndarray]:
    """Area of a posed part's upward-facing surface and its centroid (world).

    A sample faces up when its face is horizontal and its outward normal points up; for an open
    mesh, whose normals may be wound either way, when just above it is outside the part.
    """
    nz = s.normals @ rot[2]
    cand = (nz >= PARALLEL_COS if s.closed else np.abs(nz) >= PARALLEL_COS) & (s.areas > 0.0)
    if not cand.any():
        return 0.0, rot @ s.com + t
    pick = np.flatnonzero(cand)
    if not s.closed:  # the inside test is what costs: a few hundred samples place the load as well
        pick = pick[::max(1, len(pick) // UPWARD_SAMPLES)]
    pts = s.points[pick]
    up = np.ones(len(pts), dtype=bool) if s.closed else ~s.inside(pts + eps * rot[2])  # rot[2]: world up
    if not up.any():
        return 0.0, rot @ s.com + t
    areas = s.areas[pick][up] * (s.areas[cand].sum() / max(s.areas[pick].sum(), 1e-30))
    centroid = np.average(pts[up], axis=0, weights=areas)
    return float(areas.sum()), rot @ centroid + t


def judge_assembly(
    assembly: Assembly,
    poses: np.ndarray | None = None,
    config: PhysicsConfig | None = None,
    cache: HullCache | None = None,
    reference: Verdict | None = None,
) -> Verdict:
    """One-off :class:`Judge` call (a judge of its own, closed afterwards)."""
    judge = Judge(config, cache)
    try:
        return judge(assembly, poses, reference)
    finally:
        judge.close()
