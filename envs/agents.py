"""Reference agents for the assembly envs, and the episode loop that runs them.

- :class:`OracleAgent`: places every part at its ground-truth pose, in the manual's order (an
  upper bound; it reads the env's ground truth).
- :class:`RandomAgent`: uniformly random actions (a lower bound).
- :class:`ManualPAAgent`: places parts at a predictions dict's poses, in its predicted order;
  the dict is the project's predictions contract
  ``{"<id>": {"order": [...], "poses": [[tx, ty, tz, qw, qx, qy, qz], ...]}}``, so the agent
  needs no torch (the CLI produces the dict with the model when no file is given).

An agent is called as ``agent.reset(env, obs, info)`` at the start of an episode, then
``agent.act(obs)`` every step; ``env`` is the unwrapped env.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol

import numpy as np

from assembly_sim import pose as P
from envs.action import pose_to_action
from envs.base import SequentialAssemblyEnv

AGENTS = ("oracle", "random", "manual-pa")


class Agent(Protocol):
    """What :func:`run_episode` needs from an agent."""

    def reset(self, env: SequentialAssemblyEnv, obs: dict, info: dict) -> None:
        """Start an episode: ``env`` was just reset and returned ``obs``, ``info``."""
        ...

    def act(self, obs: dict) -> np.ndarray:
        """The action for observation ``obs`` (in the env's action space)."""
        ...


class _PoseAgent:
    """Shared logic: place the next part of ``self._order`` at ``self._poses``."""

    env: SequentialAssemblyEnv
    _poses: np.ndarray
    _order: list[int]

    def _action(self, obs: dict) -> np.ndarray:
        env = self.env
        if env.chooses_part:
            placed = np.asarray(obs["placed"]) > 0.5
            part = next(i for i in self._order if not placed[i])
            scores = np.full(env.max_parts, -1.0)
            scores[part] = 1.0
            return np.concatenate([pose_to_action(self._poses[part]), scores])
        part = int(np.argmax(obs["target_part"]))
        return pose_to_action(self._poses[part])


class OracleAgent(_PoseAgent):
    """Ground-truth poses in the manual's order."""

    def reset(self, env: SequentialAssemblyEnv, obs: dict, info: dict) -> None:
        self.env = env
        self._poses = env.assembly.poses
        self._order = list(env.assembly.order)

    def act(self, obs: dict) -> np.ndarray:
        return self._action(obs)


class RandomAgent:
    """Uniform actions in [-1, 1], from its own seeded generator."""

    def __init__(self, seed: int = 0) -> None:
        self.rng = np.random.default_rng(seed)

    def reset(self, env: SequentialAssemblyEnv, obs: dict, info: dict) -> None:
        self.size = env.action_space.shape[0]

    def act(self, obs: dict) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, self.size).astype(np.float32)


class ManualPAAgent(_PoseAgent):
    """Poses and order from a predictions dict (see the module docstring).

    Predicted translations outside the action's workspace are clipped to it. Without an
    ``"order"`` entry the parts are placed in index order (the order env only: the order-given
    env dictates the order itself).
    """

    def __init__(self, predictions: Mapping[str, Any]) -> None:
        if not isinstance(predictions, Mapping):
            raise ValueError("predictions must be a JSON object keyed by assembly id")
        self.predictions = predictions

    def reset(self, env: SequentialAssemblyEnv, obs: dict, info: dict) -> None:
        self.env = env
        asm = env.assembly
        if asm.id not in self.predictions:
            raise KeyError(f"no prediction for assembly {asm.id!r}")
        self._poses, self._order = parse_prediction(self.predictions[asm.id], asm.n_parts, asm.id)

    def act(self, obs: dict) -> np.ndarray:
        return self._action(obs)


def parse_prediction(entry: Any, n_parts: int, assembly_id: str = "") -> tuple[np.ndarray, list[int]]:
    """Validated ``(poses (N, 7) unit quaternions, order)`` from one predictions entry.

    Raises:
        ValueError: naming the assembly and what is wrong.
    """
    where = f"prediction for {assembly_id!r}"
    if not isinstance(entry, Mapping) or "poses" not in entry:
        raise ValueError(f"{where}: expected an object with 'poses'")
    try:
        poses = np.asarray(entry["poses"], dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: poses are not a list of numbers") from None
    if poses.ndim != 2 or poses.shape != (n_parts, 7) or not np.all(np.isfinite(poses)):
        raise ValueError(f"{where}: poses must be {n_parts} finite [tx, ty, tz, qw, qx, qy, qz] rows")
    if np.any(np.linalg.norm(poses[:, 3:], axis=1) < 1e-6):
        raise ValueError(f"{where}: a quaternion has zero norm")
    poses = np.concatenate([poses[:, :3], P.normalize_quat(poses[:, 3:])], axis=1)
    order = entry.get("order")
    if order is None:
        order = list(range(n_parts))
    try:
        order = [int(i) for i in order]
    except (TypeError, ValueError):
        raise ValueError(f"{where}: order must be a list of part indices") from None
    if sorted(order) != list(range(n_parts)):
        raise ValueError(f"{where}: order must be a permutation of 0..{n_parts - 1}")
    return poses, order


def make_agent(name: str, predictions: Mapping[str, Any] | None = None, seed: int = 0) -> Agent:
    """An agent by name: ``"oracle"``, ``"random"`` or ``"manual-pa"`` (needs ``predictions``)."""
    if name == "oracle":
        return OracleAgent()
    if name == "random":
        return RandomAgent(seed)
    if name == "manual-pa":
        if predictions is None:
            raise ValueError("the manual-pa agent needs predictions")
        return ManualPAAgent(predictions)
    raise ValueError(f"unknown agent {name!r}; expected one of {AGENTS}")


def run_episode(
    env: Any,
    agent: Agent,
    seed: int | None = None,
    options: dict | None = None,
    record: bool = False,
) -> dict[str, Any]:
    """Run one episode of ``agent`` in ``env`` (wrapped or not).

    Returns:
        ``{"return": float, "steps": int, "summary": the final info's "episode" dict,
        "infos": per-step infos, "frames": rgb frames (reset + one per step) if ``record``}``.
    """
    obs, info = env.reset(seed=seed, options=options)
    agent.reset(env.unwrapped, obs, info)
    frames = [env.render()] if record else []
    infos: list[dict] = []
    total, done = 0.0, False
    while not done:
        obs, reward, terminated, truncated, info = env.step(agent.act(obs))
        total += float(reward)
        infos.append(info)
        if record:
            frames.append(env.render())
        done = terminated or truncated
    return {
        "return": total,
        "steps": len(infos),
        "summary": info.get("episode", {}),
        "infos": infos,
        "frames": frames,
    }


__all__ = [
    "AGENTS",
    "Agent",
    "ManualPAAgent",
    "OracleAgent",
    "RandomAgent",
    "make_agent",
    "parse_prediction",
    "run_episode",
]
