"""The sequential-assembly base env: one furniture per episode, one part placed per step.

Built in the ManiSkill style: the expensive per-furniture work (manual diagrams, padded point
clouds, k-d trees; collision hulls on the first physics step) happens once in
:meth:`SequentialAssemblyEnv._load_scene` and is cached across episodes;
:meth:`_initialize_episode` only clears the placement state, and
:meth:`evaluate` produces the per-step figures that feed ``info`` and the reward. Subclasses
choose which part an action places (:meth:`_select_part`) and what the observation holds
(:meth:`_observation_spaces` / :meth:`_get_obs`).

Geometry (group-aware, decided here): when a part is placed it *claims* the ground-truth slot of
its equivalence group, among the slots no earlier placement has claimed, that looks closest by
the matching cost ``CD(T X_i, T_j X_j)`` of :mod:`assembly_sim.metrics` (a fast estimate, see
:mod:`envs.matching`); the step's part CD is the exact ``CD(T X_j, T_j X_j)`` against that slot.
The episode's PA/SR at the end use the official Hungarian matching over the whole assembly on
exact distances (so they equal :func:`assembly_sim.metrics.assembly_metrics`), computing only
the distances the assignment needs.

Physics: placed parts stay where the agent put them (each step's check rebuilds the partial
assembly from the commanded poses, which is deterministic; settled poses are reported, not
fed back). Penalties count only what the ground truth does not do itself: a pair that
interpenetrates while the matched ground-truth slots do not, and a part displaced while the same
ground-truth slots, settled alone, stay put (a manual's order can leave a part unsupported for a
step).
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from assembly_sim import pose as P
from assembly_sim.assembly import MAX_PARTS, Assembly
from assembly_sim.geometry import sampling
from assembly_sim.metrics import PA_THRESHOLD, matched_kendall_tau
from envs import action as A
from envs.matching import PartClouds, lazy_assignment
from envs.rendering import SceneRenderer
from envs.sources import AssemblySource, DatasetSource, ListSource, ProceduralSource

REWARD_MODES = ("dense", "sparse")
# Dense reward: -min(CD / CD_SCALE, 1) + CORRECT_BONUS * [CD <= 0.01]
#               - PENETRATION_PENALTY * min(new interpenetrating pairs, 2)
#               - DISPLACEMENT_PENALTY * (newly displaced parts / placed parts).
CD_SCALE = 0.1
CORRECT_BONUS = 1.0
PENETRATION_PENALTY = 0.5
DISPLACEMENT_PENALTY = 1.0
MATCH_CLAMP = 1.0
SCENE_CACHE = 32

_CORRECT_RGB = (0.35, 0.7, 0.4)
_WRONG_RGB = (0.9, 0.45, 0.25)
_LAST_RGB = (0.3, 0.55, 0.95)


@dataclass
class Scene:
    """Everything about one furniture that episodes reuse (built once, cached by source index)."""

    index: int
    assembly: Assembly
    images: np.ndarray  # (S, H, W) uint8 step diagrams
    diffs: np.ndarray  # (S, H, W) uint8 difference images
    obs_points: np.ndarray  # (M, K, 3) float32 canonical points, zero-padded
    mask: np.ndarray  # (M,) float32, 1 for real parts
    clouds: PartClouds  # canonical clouds with k-d trees and bound subsets
    gt_matrices: np.ndarray  # (N, 4, 4) ground-truth transforms
    group_of: np.ndarray  # (N,) group index per part
    physics: Any = None  # envs.physics_check.ScenePhysics, built on first physics step
    extra: dict = field(default_factory=dict)


class SequentialAssemblyEnv(gym.Env[dict, np.ndarray]):
    """Base class; see :class:`envs.manual_assembly.ManualAssemblyEnv` for the documented env."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}
    #: whether the agent chooses which part to place (action carries per-part scores)
    chooses_part = False

    def __init__(
        self,
        dataset: str | None = None,
        category: str = "chair",
        seeds: tuple[int, int] = (0, 1000),
        assemblies: Sequence[Assembly] | None = None,
        max_parts: int = MAX_PARTS,
        image_size: int = 64,
        n_points: int = 128,
        reward_mode: str = "dense",
        physics: bool = True,
        settle_seconds: float = 0.25,
        render_mode: str | None = None,
        render_size: int = 256,
    ) -> None:
        if reward_mode not in REWARD_MODES:
            raise ValueError(f"reward_mode must be one of {REWARD_MODES}, got {reward_mode!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}")
        if not 1 <= max_parts <= MAX_PARTS:
            raise ValueError(f"max_parts must be in 1..{MAX_PARTS}, got {max_parts}")
        if image_size < 8 or n_points < 1 or settle_seconds < 0:
            raise ValueError("image_size must be >= 8, n_points >= 1 and settle_seconds >= 0")
        self.max_parts = int(max_parts)
        self.image_size = int(image_size)
        self.n_points = int(n_points)
        self.reward_mode = reward_mode
        self.physics = bool(physics)
        self.settle_seconds = float(settle_seconds)
        self.render_mode = render_mode
        self.render_size = int(render_size)
        self.source = self._make_source(dataset, category, seeds, assemblies)

        m, s = self.max_parts, self.image_size
        self.observation_space = spaces.Dict(
            {
                "diagram": spaces.Box(0, 255, (1, s, s), np.uint8),
                "diagram_diff": spaces.Box(0, 255, (1, s, s), np.uint8),
                "part_points": spaces.Box(-1.0, 1.0, (m, self.n_points, 3), np.float32),
                "part_mask": spaces.Box(0.0, 1.0, (m,), np.float32),
                "placed": spaces.Box(0.0, 1.0, (m,), np.float32),
                "placed_poses": spaces.Box(-1.0, 1.0, (m, 7), np.float32),
                "step": spaces.Discrete(m + 1),
                **self._observation_spaces(),
            }
        )
        n_act = A.POSE_DIMS + (m if self.chooses_part else 0)
        self.action_space = spaces.Box(-1.0, 1.0, (n_act,), np.float32)

        self._scenes: OrderedDict[int, Scene] = OrderedDict()
        self._renderer = SceneRenderer()
        # One PyBullet world and one hull cache per env, shared by its scenes (both connect or
        # load lazily and pickle without process-bound state).
        self._world: Any = None
        self._hull_cache: Any = None
        self.scene: Scene | None = None
        self._episode_ready = False

    # ----------------------------------------------------------------- construction hooks
    def _make_source(
        self,
        dataset: str | None,
        category: str,
        seeds: tuple[int, int],
        assemblies: Sequence[Assembly] | None,
    ) -> AssemblySource:
        if assemblies is not None:
            source: AssemblySource = ListSource(assemblies)
        elif dataset is not None:
            source = DatasetSource(dataset)
        else:
            source = ProceduralSource(category, tuple(seeds), max_parts=self.max_parts)
        return source

    def _observation_spaces(self) -> dict[str, spaces.Space]:
        """Extra observation entries of a subclass."""
        return {}

    # ------------------------------------------------------------------------ scene / episode
    @property
    def assembly(self) -> Assembly:
        """The current episode's furniture (ground truth included: agents with privileges read it)."""
        if self.scene is None:
            raise RuntimeError("call reset() first")
        return self.scene.assembly

    def _load_scene(self, index: int) -> Scene:
        """Build (or fetch from the cache) the per-furniture data of source entry ``index``."""
        if index in self._scenes:
            self._scenes.move_to_end(index)
            return self._scenes[index]
        asm = self.source[index]
        n = asm.n_parts
        if n > self.max_parts:
            raise ValueError(f"assembly {asm.id} has {n} parts, more than max_parts={self.max_parts}")
        images, diffs = self._render_manual(asm)
        obs_points = np.zeros((self.max_parts, self.n_points, 3), np.float32)
        subsets: dict[int, np.ndarray] = {}
        for i, part in enumerate(asm.parts):
            pts = np.asarray(part.points, dtype=np.float64)
            # Equivalent parts share one points array: one subset serves the group.
            key = id(part.points)
            if key not in subsets:
                subsets[key] = sampling.farthest_point_sampling(pts, self.n_points)
            chosen = pts[subsets[key]]
            if len(chosen) < self.n_points:  # fewer points than asked: repeat them cyclically
                chosen = chosen[np.arange(self.n_points) % len(chosen)]
            obs_points[i] = np.clip(chosen, -1.0, 1.0)
        mask = np.zeros(self.max_parts, np.float32)
        mask[:n] = 1.0
        scene = Scene(
            index=index,
            assembly=asm,
            images=images,
            diffs=diffs,
            obs_points=obs_points,
            mask=mask,
            clouds=PartClouds([p.points for p in asm.parts]),
            gt_matrices=P.pose_to_matrix(asm.poses),
            group_of=asm.group_ids,
        )
        self._scenes[index] = scene
        if len(self._scenes) > SCENE_CACHE:
            self._scenes.popitem(last=False)
        return scene

    def _render_manual(self, asm: Assembly, size: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The manual's step diagrams and difference images, ``(S, size, size)`` uint8 each.

        ``size`` defaults to the observation's image size.
        """
        from assembly_sim.manual import render_manual

        manual = render_manual(asm, order=asm.order, size=self.image_size if size is None else size)
        return np.asarray(manual.images, dtype=np.uint8), np.asarray(manual.diffs, dtype=np.uint8)

    def _initialize_episode(self) -> None:
        """Clear the placement state (cheap: the scene is already built)."""
        n = self.assembly.n_parts
        self._placed = np.zeros(n, dtype=bool)
        self._poses = np.tile(P.IDENTITY_POSE, (n, 1))
        self._slot_of = np.full(n, -1, dtype=np.int64)  # GT slot claimed by each placed part
        self._claimed = np.zeros(n, dtype=bool)
        # [gt slot, part] clamped matching cost CD(T_part X_part, T_slot X_slot): a lower bound
        # until computed exactly (see envs.matching).
        self._cost = np.full((n, n), MATCH_CLAMP)
        self._exact = np.zeros((n, n), dtype=bool)
        self._mats = np.tile(np.eye(4), (n, 1, 1))
        self._part_cd = np.full(n, np.nan)  # CD of each placed part against its claimed slot
        self._sequence: list[int] = []
        self._physics_log: list[dict] = []
        self._last_step: dict[str, Any] = {}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict, dict]:
        """Start an episode on a furniture drawn from the source with the env's RNG.

        ``options`` may name the furniture: ``{"index": k}`` (source entry) or ``{"assembly_id": id}``.
        """
        super().reset(seed=seed)
        options = options or {}
        if "assembly_id" in options:
            try:
                index = self.source.index_of(str(options["assembly_id"]))
            except KeyError:
                raise ValueError(
                    f"no assembly with id {options['assembly_id']!r} in this env's source"
                ) from None
        elif "index" in options:
            index = int(options["index"])
            if not 0 <= index < len(self.source):
                raise ValueError(f"index {index} out of range 0..{len(self.source) - 1}")
        else:
            index = int(self.np_random.integers(len(self.source)))
        self.scene = self._load_scene(index)
        self._initialize_episode()
        self._episode_ready = True
        asm = self.assembly
        info = {"assembly_id": asm.id, "category": asm.category, "n_parts": asm.n_parts, "index": index}
        return self._get_obs(), info

    # ----------------------------------------------------------------------------- stepping
    def _select_part(self, action: np.ndarray) -> int:
        """Which part the (clipped) action places."""
        raise NotImplementedError

    def step(self, action: np.ndarray) -> tuple[dict, float, bool, bool, dict]:
        """Place one part at the action's pose; see the class docstring for the reward and ``info``."""
        if not self._episode_ready:
            raise RuntimeError("the episode is over (or never started): call reset() first")
        a = A.check_action(action, self.action_space.shape[0])
        part = self._select_part(a)
        pose = A.action_to_pose(a)
        self._place(part, pose)
        info = self.evaluate()
        terminated = bool(self._placed.all())
        if terminated:
            info["episode"] = self._episode_summary()
            info["is_success"] = bool(info["episode"]["sr"] == 1.0)
            self._episode_ready = False
        if self.reward_mode == "dense":
            reward = self.compute_dense_reward(info)
        else:
            reward = self.compute_sparse_reward(info, terminated)
        return self._get_obs(), float(reward), terminated, False, info

    def _place(self, part: int, pose: np.ndarray) -> None:
        asm = self.assembly
        clouds, gt = self.scene.clouds, self.scene.gt_matrices
        self._placed[part] = True
        self._poses[part] = pose
        self._sequence.append(part)
        t_part = self._mats[part] = P.pose_to_matrix(pose)
        group = asm.groups[self.scene.group_of[part]]
        free = [j for j in group if not self._claimed[j]]
        estimate = {}
        if len(group) > 1:
            for j in group:
                low, estimate[j] = clouds.bounds(part, t_part, j, gt[j])
                self._cost[j, part] = min(low, MATCH_CLAMP)
        # Claim the free slot that looks closest (a cheap estimate; the final matching is exact).
        slot = min(free, key=lambda j: (estimate.get(j, 0.0), j))
        matched = clouds.chamfer(part, t_part, slot, gt[slot])
        self._cost[slot, part] = min(matched, MATCH_CLAMP)
        self._exact[slot, part] = True
        self._claimed[slot] = True
        self._slot_of[part] = slot
        # The part's distance puts its pose on the slot's own points (as the official metric).
        cd = matched if clouds.same(part, slot) else clouds.chamfer(slot, t_part, slot, gt[slot])
        self._part_cd[part] = cd
        self._last_step = {"part": part, "slot": slot, "cd": float(cd)}
        if self.physics:
            self._last_step["physics"] = self._physics_check(part)

    def _physics_check(self, part: int) -> dict[str, Any]:
        """Interpenetration and settling of the partial assembly after placing ``part``."""
        from envs.physics_check import check_placement

        return check_placement(self, part)

    def evaluate(self) -> dict[str, Any]:
        """Per-step figures of the last placement (fresh objects every call)."""
        last = self._last_step
        info: dict[str, Any] = {
            "step": len(self._sequence) - 1,
            "part": int(last["part"]),
            "matched_part": int(last["slot"]),
            "part_cd": float(last["cd"]),
            "correct": bool(last["cd"] <= PA_THRESHOLD),
            "placed_count": int(self._placed.sum()),
        }
        if self.physics:
            info.update({k: (list(v) if isinstance(v, list) else v) for k, v in last["physics"].items()})
        return info

    def _episode_summary(self) -> dict[str, Any]:
        """PA/SR/KT after the official Hungarian matching, and the physics totals."""
        asm = self.assembly
        n = asm.n_parts
        clouds, gt = self.scene.clouds, self.scene.gt_matrices
        perm = np.arange(n)
        for g in asm.groups:
            if len(g) > 1:
                g = np.asarray(g)

                def exact(r: int, c: int, g: np.ndarray = g) -> float:
                    return min(clouds.chamfer(g[c], self._mats[g[c]], g[r], gt[g[r]]), MATCH_CLAMP)

                rows, cols = lazy_assignment(self._cost[np.ix_(g, g)], self._exact[np.ix_(g, g)], exact)
                perm[g[rows]] = g[cols]
        part_cd = np.empty(n)
        for j in range(n):
            i = perm[j]
            cached = self._slot_of[i] == j
            part_cd[j] = self._part_cd[i] if cached else clouds.chamfer(j, self._mats[i], j, gt[j])
        ok = part_cd <= PA_THRESHOLD
        summary: dict[str, Any] = {
            "assembly_id": asm.id,
            "category": asm.category,
            "n_parts": n,
            "pa": float(ok.mean()),
            "sr": float(ok.all()),
            "kt": matched_kendall_tau(self._sequence, perm, asm.order),
            "part_cd": [float(d) for d in part_cd],
            "order": [int(k) for k in self._sequence],
        }
        if self.physics:
            from envs.physics_check import episode_physics

            summary["physics"] = episode_physics(self)
        return summary

    def compute_dense_reward(self, info: dict[str, Any]) -> float:
        """Shaped reward of one placement (see the module constants)."""
        r = -min(info["part_cd"] / CD_SCALE, 1.0) + CORRECT_BONUS * float(info["correct"])
        if self.physics:
            r -= PENETRATION_PENALTY * min(info["new_interpenetrations"], 2)
            r -= DISPLACEMENT_PENALTY * info["new_displaced"] / max(info["placed_count"], 1)
        return float(r)

    def compute_sparse_reward(self, info: dict[str, Any], terminated: bool) -> float:
        """1 on the last step when every part is within the PA threshold, else 0."""
        return float(terminated and info["is_success"])

    # -------------------------------------------------------------------------- observation
    def _get_obs(self) -> dict[str, Any]:
        scene = self.scene
        n = self.assembly.n_parts
        k = min(len(self._sequence), len(scene.images) - 1)
        placed = np.zeros(self.max_parts, np.float32)
        placed[:n] = self._placed
        poses = np.zeros((self.max_parts, 7), np.float32)
        poses[:n][self._placed] = self._poses[self._placed]
        obs = {
            "diagram": scene.images[k][None].copy(),
            "diagram_diff": scene.diffs[k][None].copy(),
            "part_points": scene.obs_points.copy(),
            "part_mask": scene.mask.copy(),
            "placed": placed,
            "placed_poses": np.clip(poses, -1.0, 1.0),
            "step": int(len(self._sequence)),
        }
        obs.update(self._extra_obs())
        return obs

    def _extra_obs(self) -> dict[str, Any]:
        return {}

    # ---------------------------------------------------------------------------- rendering
    def render(self) -> np.ndarray | None:
        """``rgb_array``: the current step diagram beside a shaded view of the placed parts.

        Placed parts are green when within the PA threshold of their matched slot, orange
        otherwise; the part placed last is blue. Returns ``(render_size, 2 * render_size, 3)`` uint8.
        """
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        if self.scene is None:
            raise RuntimeError("call reset() before render()")
        asm = self.assembly
        self._renderer.load(asm, key=(self.scene.index, asm.id))
        colors = np.array(
            [_CORRECT_RGB if c <= PA_THRESHOLD else _WRONG_RGB for c in np.nan_to_num(self._part_cd)]
        )
        if self._sequence:
            colors[self._sequence[-1]] = _LAST_RGB
        size = self.render_size
        scene_img = self._renderer.render(self._poses, self._placed, colors, size, size)
        # The diagram of the step just done, beside what the agent made of it; drawn at the
        # picture's size once per furniture (the observation's diagrams are too small to watch).
        if self.scene.extra.get("render_size") != size:
            self.scene.extra["render_images"] = self._render_manual(asm, size)[0]
            self.scene.extra["render_size"] = size
        images = self.scene.extra["render_images"]
        k = min(max(len(self._sequence) - 1, 0), len(images) - 1)
        diagram = images[k]
        return np.concatenate([np.repeat(diagram[:, :, None], 3, axis=2), scene_img], axis=1)

    def close(self) -> None:
        """Release the PyBullet clients (safe to call twice)."""
        self._renderer.close()
        if self._world is not None:
            self._world.close()
