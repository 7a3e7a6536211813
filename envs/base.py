"""The sequential-assembly base env: the Gymnasium API (spaces, reset, step, render).

One furniture per episode, one part placed per step. The pieces it composes:
:mod:`envs.scene` (the per-furniture data, built once in :meth:`SequentialAssemblyEnv._load_scene`
and cached across episodes), :mod:`envs.scoring` (the group-aware geometry of each placement and
of the finished episode), :mod:`envs.placement_physics` (the project's physics judge on the
placed parts after each placement, against the ground truth of their slots) and :mod:`envs.reward`
(the reward's named terms). :meth:`_initialize_episode` only
clears the placement state, and :meth:`evaluate` produces the per-step figures that feed ``info``
and the reward. Subclasses choose which part an action places (:meth:`_select_part`) and what the
observation holds (:meth:`_observation_spaces` / :meth:`_get_obs`).

Physics: placed parts stay where the agent put them; after each placement the env's
:class:`~assembly_sim.physics.judge.Judge`, built from one :class:`PhysicsConfig` (the env's
``physics_modes`` and ``settle_seconds``), judges the placed parts at their commanded poses (a
pure function of them: deterministic; settled poses are reported, not fed back). Penalties count
only what the ground truth of the same slots does not do itself (a manual's order can leave a
partial ground truth unstable for a step). :func:`envs.placement_physics.judge_placement` reads
what the env hands it and returns its verdicts; only the env writes its own state.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from assembly_sim import pose as P
from assembly_sim.assembly import MAX_PARTS, Assembly
from assembly_sim.metrics import PA_THRESHOLD
from assembly_sim.physics.config import PhysicsConfig
from envs import action as A
from envs import reward as R
from envs.rendering import SceneRenderer
from envs.scene import Scene, build_scene
from envs.scoring import SlotScoring
from envs.sources import AssemblySource, DatasetSource, ListSource, ProceduralSource

if TYPE_CHECKING:
    from assembly_sim.physics.judge import Judge
    from envs.placement_physics import PlacementPhysics, ScenePhysics

REWARD_MODES = R.REWARD_MODES
PHYSICS_MODES = ("jointed", "welded")
"""The env's default physics modes: both static equilibria (LPs, milliseconds); ``"free"``
settling is simulated on collision hulls (CoACD on a furniture's first episode)."""
SCENE_CACHE = 32

_CORRECT_RGB = (0.35, 0.7, 0.4)
_WRONG_RGB = (0.9, 0.45, 0.25)
_LAST_RGB = (0.3, 0.55, 0.95)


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
        physics_modes: Sequence[str] = PHYSICS_MODES,
        settle_seconds: float = 0.25,
        render_mode: str | None = None,
        render_size: int = 256,
        distance_cost_weight: float = 1.0,
        correct_reward_weight: float = 1.0,
        penetration_cost_weight: float = 0.5,
        stability_cost_weight: float = 1.0,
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
        self.reward_weights = R.RewardWeights(
            distance_cost_weight, correct_reward_weight, penetration_cost_weight, stability_cost_weight
        )
        self.physics = bool(physics)
        if isinstance(physics_modes, str):
            raise ValueError(f"physics_modes must be a sequence of mode names, got {physics_modes!r}")
        #: the judge's settings (the evaluation's defaults but for the modes and settling time)
        self.physics_config = PhysicsConfig(modes=tuple(physics_modes), settle_seconds=float(settle_seconds))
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
        # One judge per env, shared by its scenes (created on the first physics step; its hull
        # cache and PyBullet scene, needed by the free mode only, load or connect lazily and
        # pickle without process-bound state).
        self._judge: Judge | None = None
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
        scene = build_scene(index, asm, images, diffs, self.max_parts, self.n_points)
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
        self._scoring = SlotScoring(self.scene)
        self._sequence: list[int] = []
        self._physics_steps: list[PlacementPhysics] = []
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
        terms = self.reward_terms(info, terminated)
        info.update({f"reward_{name}": value for name, value in terms.items()})
        return self._get_obs(), R.total(terms), terminated, False, info

    def _place(self, part: int, pose: np.ndarray) -> None:
        self._placed[part] = True
        self._poses[part] = pose
        self._sequence.append(part)
        slot, cd = self._scoring.place(part, pose)
        self._last_step = {"part": part, "slot": slot, "cd": cd}
        if self.physics:
            self._last_step["physics"] = self._judge_placement(part)
            self._physics_steps.append(self._last_step["physics"])

    # ------------------------------------------------------------------------------ physics
    def _scene_physics(self) -> ScenePhysics:
        """The current scene's physics state, built on first use (and the env's judge with it)."""
        from assembly_sim.physics.judge import Judge
        from envs.placement_physics import ScenePhysics

        if self._judge is None:
            self._judge = Judge(self.physics_config)
        if self.scene.physics is None:
            asm = self.scene.assembly
            hulls = self._judge.cache.assembly_hulls(asm) if self._judge.simulates else None
            self.scene.physics = ScenePhysics(asm, hulls)
        return self.scene.physics

    def _judge_placement(self, part: int) -> PlacementPhysics:
        """The judge's verdict on the placed parts after placing ``part``, and their slots' reference."""
        from envs.placement_physics import judge_placement

        phys = self._scene_physics()
        placed = [int(i) for i in np.flatnonzero(self._placed)]
        return judge_placement(self._judge, phys, part, placed, self._poses.copy(), self._scoring.slot_of)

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
            info.update(last["physics"].info())
        return info

    def _episode_summary(self) -> dict[str, Any]:
        """PA/SR/KT after the official Hungarian matching, and the physics totals."""
        asm = self.assembly
        summary: dict[str, Any] = {
            "assembly_id": asm.id,
            "category": asm.category,
            "n_parts": asm.n_parts,
            **self._scoring.episode_metrics(self._sequence),
            "order": [int(k) for k in self._sequence],
        }
        if self.physics:
            from envs.placement_physics import episode_physics

            summary["physics"] = episode_physics(self._physics_steps)
        return summary

    def reward_terms(self, info: dict[str, Any], terminated: bool) -> dict[str, float]:
        """The reward's named terms for the last step, whose ``info`` is given (see
        :mod:`envs.reward`); the reward is their sum."""
        if self.reward_mode == "dense":
            physics = self._last_step.get("physics") if self.physics else None
            return R.dense_terms(info["part_cd"], info["correct"], physics, self.reward_weights)
        return R.sparse_terms(info, terminated)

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
            [_CORRECT_RGB if c <= PA_THRESHOLD else _WRONG_RGB for c in np.nan_to_num(self._scoring.part_cd)]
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
        if self._judge is not None:
            self._judge.close()
