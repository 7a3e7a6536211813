"""Run a reference agent for a number of episodes and summarise them (the ``rollout`` command).

Episodes are deterministic: episode ``k`` is source entry ``k`` (procedural furniture seed
``seed + k``, or the dataset's ``k``-th assembly; with predictions, the ``k``-th assembly that has
one), reset with seed ``seed + k``. With physics, each episode's record carries the judge's final
verdict on the whole placed assembly (every record field of
:class:`~assembly_sim.physics.verdict.Verdict`, lists as their lengths), whether it stands
(:func:`envs.placement_physics.stability`) and how many steps left the partial assembly newly
unstable.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import envs
from assembly_sim.physics.verdict import RECORD_FIELDS, RECORD_KEYS
from envs.agents import make_agent, run_episode
from envs.base import PHYSICS_MODES
from envs.recording import episode_gif

if TYPE_CHECKING:
    from assembly_sim.predictions_file import Prediction


def rollout(
    agent: str,
    predictions: Mapping[str, Prediction] | None = None,
    category: str = "chair",
    dataset: str | None = None,
    episodes: int = 5,
    seed: int = 0,
    choose_order: bool = False,
    physics: bool = True,
    physics_modes: Sequence[str] = PHYSICS_MODES,
    reward_mode: str = "dense",
    settle_seconds: float = 0.25,
    gif: str | Path | None = None,
    progress: bool = True,
    max_parts: int = 20,
    predictions_path: str | Path | None = None,
) -> dict[str, Any]:
    """Run ``episodes`` episodes of ``agent`` and return per-episode records and their means.

    Args:
        agent: ``"oracle"``, ``"random"`` or ``"manual-pa"`` (needs ``predictions``).
        predictions: the predictions by assembly id, for ``manual-pa`` (:func:`load_predictions`,
            :func:`predict_with_model`, or raw entries held to the file's rule).
        category, dataset: the furniture source (a dataset folder takes precedence).
        choose_order: use ``ManualAssemblyOrder-v1`` (the agent picks the parts' order).
        physics, physics_modes, reward_mode, settle_seconds, max_parts: the env's arguments.
        gif: write the first episode as an animated GIF there.
        predictions_path: the file ``predictions`` came from, named by the :class:`UserError`
            raised when no prediction fits the source or one does not fit its assembly.
    Returns:
        ``{"env_id", "agent", "episodes": [record, ...], "mean": {...}, "gif": path or None}``.
    """
    if episodes < 1:
        raise ValueError("episodes must be >= 1")
    env_id = envs.ORDER_CHOSEN_ID if choose_order else envs.ORDER_GIVEN_ID
    source: dict[str, Any] = (
        {"dataset": dataset} if dataset else {"category": category, "seeds": (seed, seed + episodes)}
    )
    env = gym.make(
        env_id,
        **source,
        physics=physics,
        physics_modes=tuple(physics_modes),
        reward_mode=reward_mode,
        settle_seconds=settle_seconds,
        max_parts=max_parts,
        render_mode="rgb_array" if gif else None,
    )
    try:
        preds = predictions if agent == "manual-pa" else None
        pick = _episode_options(env.unwrapped.source, episodes, preds, predictions_path)
        if agent == "manual-pa":
            _check_predictions(env.unwrapped.source, pick, predictions, predictions_path)
        actor = make_agent(agent, predictions, seed=seed)
        records, gif_path = [], None
        for k, options in enumerate(tqdm(pick, desc=f"rollout {agent}", unit="ep", disable=not progress)):
            result = run_episode(env, actor, seed=seed + k, options=options, record=bool(gif) and k == 0)
            if gif and k == 0:
                gif_path = str(episode_gif(result, gif, fps=env.metadata["render_fps"]))
            records.append(_record(result))
    finally:
        env.close()
    return {"env_id": env_id, "agent": agent, "episodes": records, "mean": _means(records), "gif": gif_path}


def _episode_options(
    source: Any, episodes: int, predictions: Mapping[str, Any] | None, path: str | Path | None = None
) -> list[dict]:
    if predictions is None:
        return [{"index": k % len(source)} for k in range(episodes)]
    ids = [source.id_of(k) for k in range(len(source))]
    have = [i for i in ids if i in predictions]
    if not have:
        from assembly_sim.errors import UserError

        raise UserError(f"no assembly of the env's source (e.g. {ids[0]!r}) has a prediction", path)
    return [{"assembly_id": have[k % len(have)]} for k in range(episodes)]


def _check_predictions(
    source: Any, pick: list[dict], predictions: Mapping[str, Any], path: str | Path | None
) -> None:
    """Raise :class:`UserError` (naming ``path``) when a chosen prediction does not fit its assembly."""
    from envs.agents import resolve_prediction

    for asm_id in dict.fromkeys(o["assembly_id"] for o in pick):
        n = source[source.index_of(asm_id)].n_parts
        resolve_prediction(predictions[asm_id], n, asm_id, None if path is None else str(path))


def _record(result: dict[str, Any]) -> dict[str, Any]:
    s = result["summary"]
    rec = {
        "id": s["assembly_id"],
        "category": s["category"],
        "n_parts": s["n_parts"],
        "return": result["return"],
        "pa": s["pa"],
        "sr": s["sr"],
        "kt": s["kt"],
    }
    if "physics" in s:
        ph = s["physics"]
        rec.update({k: len(ph[k]) if isinstance(ph[k], list) else ph[k] for k in RECORD_KEYS})
        rec["stable"] = ph["stable"]
        rec["steps_unstable"] = ph["steps_unstable"]
    return rec


def _means(records: list[dict[str, Any]]) -> dict[str, float | None]:
    """Per numeric key, the mean over the episodes that have a value (None: none has)."""
    keys = [k for k, v in records[0].items() if k not in ("id", "category", "n_parts")
            and all(r[k] is None or isinstance(r[k], bool | int | float) for r in records)]
    out: dict[str, float | None] = {}
    for k in keys:
        vals = [float(r[k]) for r in records if r.get(k) is not None]
        out[k] = float(np.mean(vals)) if vals else None
    return out


def format_summary(summary: dict[str, Any]) -> str:
    """A human-readable table of a :func:`rollout` summary: with physics, the verdict's
    per-assembly columns (``column`` in :data:`~assembly_sim.physics.verdict.RECORD_FIELDS`) that
    some episode measured, and the steps left unstable."""
    rows = summary["episodes"]
    cols: dict[str, str] = {}
    if "plausible" in rows[0]:
        cols = {k: m["title"] for k, m in RECORD_FIELDS.items()
                if m["column"] and any(r[k] is not None for r in rows)}
        cols["steps_unstable"] = "unstable steps"
    head = f"{'id':<24} {'parts':>5} {'return':>8} {'PA':>5} {'SR':>5} {'KT':>6}"
    head += "".join(f" {title:>{max(len(title), 5)}}" for title in cols.values())
    lines = [f"{summary['env_id']}  agent={summary['agent']}", head]

    def fmt(r: dict[str, Any], name: str, parts: str) -> str:
        kt = "-" if r.get("kt") is None else f"{r['kt']:.2f}"
        line = f"{name:<24} {parts:>5} {r['return']:8.3f} {r['pa']:5.2f} {r['sr']:5.2f} {kt:>6}"
        for k, title in cols.items():
            v = r.get(k)
            line += " " + _num(float(v) if isinstance(v, bool) else v, max(len(title), 5))
        return line

    for r in rows:
        lines.append(fmt(r, r["id"][:24], str(r["n_parts"])))
    lines.append(fmt(summary["mean"], f"mean of {len(rows)}", ""))
    if summary.get("gif"):
        lines.append(f"gif: {summary['gif']}")
    return "\n".join(lines)


def _num(v: float | None, width: int) -> str:
    """Integers as integers (per-episode counts), other numbers with three decimals (means,
    depths); a figure not measured (a mode not run) as ``-``."""
    if v is None:
        return f"{'-':>{width}}"
    return f"{v:{width}d}" if isinstance(v, int) and not isinstance(v, bool) else f"{float(v):{width}.3f}"


def check_source(category: str, dataset: str | None) -> None:
    """Raise :class:`UserError` for a dataset folder that does not exist or an unknown category."""
    from assembly_sim.errors import UserError

    if dataset is not None:
        from assembly_sim.datasets.opener import load_dataset

        if len(load_dataset(dataset)) == 0:  # reads the index only
            raise UserError("dataset has no assemblies", dataset)
        return
    from assembly_sim.datasets.procedural import CATEGORIES

    if category != "all" and category not in CATEGORIES:
        raise UserError(f"unknown category {category!r}; expected one of {', '.join(CATEGORIES)} or all")


def load_predictions(path: str | Path) -> dict[str, Prediction]:
    """A predictions file, read and validated by the file's one reader (as ``evaluate`` reads it)."""
    from assembly_sim.predictions_file import read_predictions

    return read_predictions(path).predictions


def predict_with_model(
    dataset: str | Path, checkpoint: str | Path | None, progress: bool = True
) -> dict[str, Prediction]:
    """Run the Manual-PA model on a dataset folder (manuals rendered): its predictions by id.

    The model package (torch) is imported only here.
    """
    from assembly_sim.errors import UserError

    if checkpoint is None:
        raise UserError("--agent manual-pa without --predictions needs --checkpoint (a trained model)")
    try:
        from model.predict import predict_assemblies
    except ImportError as err:
        raise UserError(f"the model package is not available ({err})") from None
    return predict_assemblies(dataset, checkpoint, progress=progress)[0]
