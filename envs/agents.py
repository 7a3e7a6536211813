"""Reference agents for the assembly envs, and the episode loop that runs them.

- :class:`OracleAgent`: places every part at its ground-truth pose, in the manual's order (an
  upper bound; it reads the env's ground truth).
- :class:`RandomAgent`: uniformly random actions (a lower bound).
- :class:`ManualPAAgent`: places parts at predicted poses, in the predicted order: the
  predictions file's content (:func:`assembly_sim.predictions_file.read_predictions`), or the
  model's predictions (:func:`model.predict.predict_assemblies`), or a dict of raw entries
  ``{"<id>": {"order": [...], "poses": [[tx, ty, tz, qw, qx, qy, qz], ...]}}`` held to the
  file's rule; the agent needs no torch.

An agent is called as ``agent.reset(env, obs, info)`` at the start of an episode, then
``agent.act(obs)`` every step; ``env`` is the unwrapped env.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol

import numpy as np

from assembly_sim.predictions_file import Prediction, check_fits, parse_entry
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
    """Poses and order from predictions by assembly id (see the module docstring).

    Predicted translations outside the action's workspace are clipped to it. Without an
    ``order`` the parts are placed in index order (the order env only: the order-given env
    dictates the order itself).
    """

    def __init__(self, predictions: Mapping[str, Prediction | Mapping[str, Any]]) -> None:
        if not isinstance(predictions, Mapping):
            raise ValueError("predictions must be a mapping keyed by assembly id")
        self.predictions = predictions

    def reset(self, env: SequentialAssemblyEnv, obs: dict, info: dict) -> None:
        self.env = env
        asm = env.assembly
        if asm.id not in self.predictions:
            raise KeyError(f"no prediction for assembly {asm.id!r}")
        self._poses, self._order = resolve_prediction(self.predictions[asm.id], asm.n_parts, asm.id)

    def act(self, obs: dict) -> np.ndarray:
        return self._action(obs)


def resolve_prediction(
    entry: Prediction | Mapping[str, Any], n_parts: int, assembly_id: str, source: str | None = None
) -> tuple[np.ndarray, list[int]]:
    """``(poses (N, 7), placement order)`` of one prediction, held to the predictions file's rule
    (:func:`assembly_sim.predictions_file.parse_entry` for a raw entry, then
    :func:`~assembly_sim.predictions_file.check_fits`); no order means index order.

    Raises:
        UserError: naming ``source`` (when given), the assembly and what is wrong.
    """
    pred = entry if isinstance(entry, Prediction) else parse_entry(assembly_id, entry, source)[0]
    check_fits(assembly_id, pred, n_parts, source)
    order = list(range(n_parts)) if pred.order is None else [int(i) for i in pred.order]
    return np.asarray(pred.poses, dtype=np.float64), order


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
    "resolve_prediction",
    "run_episode",
]
