"""Reference agents on generated furniture, the predictions agent, GIF recording, the rollout command."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
from PIL import Image

import envs
from assembly_sim.cli import main
from assembly_sim.datasets.procedural import CATEGORIES, generate
from assembly_sim.errors import UserError
from assembly_sim.predictions_file import Prediction
from envs.agents import ManualPAAgent, OracleAgent, RandomAgent, make_agent, resolve_prediction, run_episode
from envs.recording import episode_gif
from tests.common import box_table


@pytest.fixture(scope="module")
def furniture():
    return [generate(c, s) for c in CATEGORIES for s in (0, 1, 2)]


@pytest.mark.parametrize("env_id", envs.ENV_IDS)
def test_oracle_succeeds_on_every_category_with_physics(env_id, furniture):
    # Both ids share the physics: the order env sees one furniture per category (test time).
    furniture = furniture if env_id == envs.ORDER_GIVEN_ID else furniture[::3]
    env = gym.make(env_id, assemblies=furniture, image_size=40)
    for k, asm in enumerate(furniture):
        result = run_episode(env, OracleAgent(), seed=k, options={"index": k})
        s = result["summary"]
        assert s["assembly_id"] == asm.id
        assert s["pa"] == 1.0 and s["sr"] == 1.0 and s["kt"] == pytest.approx(1.0), (asm.id, s)
        # The ground truth is physically sensible: the final verdict is the ground truth's own,
        # no step overlaps or stands worse than its slots, so no physics penalty.
        ph = s["physics"]
        assert ph["plausible"] and ph["stable"] and ph["welded_stable"], (asm.id, ph)
        assert ph["connected"] and ph["rooted"] and ph["new_interpenetrating_pairs"] == [], (asm.id, ph)
        assert ph["gt"]["plausible"] and ph["steps_unstable"] == ph["steps_with_new_interpenetrations"] == 0
        for info in result["infos"]:
            assert info["reward_penetration"] == info["reward_stability"] == 0.0, (asm.id, info)
            assert info["new_interpenetrations"] == 0 and info["new_unsupported_parts"] == []
        assert result["return"] == pytest.approx(asm.n_parts, abs=1e-6)
        assert result["infos"][-1]["is_success"]
    env.close()


@pytest.mark.parametrize("env_id", envs.ENV_IDS)
def test_random_agent_essentially_never_succeeds(env_id, furniture):
    env = gym.make(env_id, assemblies=furniture, image_size=40, physics=False)
    agent = RandomAgent(seed=0)
    results = [run_episode(env, agent, seed=k) for k in range(12)]
    assert all(r["summary"]["sr"] == 0.0 for r in results)
    assert np.mean([r["summary"]["pa"] for r in results]) < 0.1
    assert np.mean([r["return"] for r in results]) < 0.0


def test_random_agent_is_penalised_by_physics(furniture):
    env = gym.make(envs.ORDER_GIVEN_ID, assemblies=furniture[:2], image_size=40)
    result = run_episode(env, RandomAgent(seed=3), seed=0, options={"index": 0})
    ph = result["summary"]["physics"]
    # Random parts hover, touch by a corner or stand on one: they do not stand, and the env says so.
    assert ph["steps_unstable"] > 0 and not ph["plausible"] and not ph["stable"]
    assert ph["gt"]["plausible"]
    assert any(info["reward_stability"] < 0 for info in result["infos"])


def test_manual_pa_agent_follows_the_predictions(furniture):
    asm = furniture[0]
    rng = np.random.default_rng(0)
    order = list(rng.permutation(asm.n_parts))
    poses = asm.poses.copy()
    wrong = order[0]
    poses[wrong, :3] += [0.2, 0.0, 0.1]  # one part clearly misplaced
    predictions = {asm.id: {"order": [int(i) for i in order], "poses": poses.tolist()}}
    env = gym.make(envs.ORDER_CHOSEN_ID, assemblies=[asm], image_size=40, physics=False)
    result = run_episode(env, ManualPAAgent(predictions), seed=0)
    s = result["summary"]
    assert s["order"] == order
    assert s["pa"] == pytest.approx(1 - 1 / asm.n_parts)
    assert [i["correct"] for i in result["infos"]] == [p != wrong for p in order]
    with pytest.raises(KeyError, match="no prediction"):
        run_episode(env, ManualPAAgent({}), seed=0)


def test_predictions_are_held_to_the_predictions_file_rule():
    with pytest.raises(UserError, match="1 poses but the assembly has 2 parts"):
        resolve_prediction({"poses": [[0, 0, 0, 1, 0, 0, 0]]}, 2, "a")
    with pytest.raises(UserError, match="permutation"):
        resolve_prediction({"poses": [[0, 0, 0, 1, 0, 0, 0]] * 2, "order": [0, 0]}, 2, "a")
    # The same quaternion rule as evaluate's: renormalised within 1e-3 of unit, refused beyond.
    for q0 in (0.0, 2.0):
        with pytest.raises(UserError, match="not unit") as info:
            resolve_prediction({"poses": [[0, 0, 0, q0, 0, 0, 0]]}, 1, "a", source="p.json")
        assert str(info.value).startswith("p.json: assembly 'a'")
    poses, order = resolve_prediction({"poses": [[0, 0, 0, 1.0005, 0, 0, 0]]}, 1, "a")
    assert poses[0, 3] == 1.0 and order == [0]
    poses, order = resolve_prediction(Prediction(np.array([[0, 0, 0, 1.0, 0, 0, 0]]), [0]), 1, "a")
    assert order == [0]
    with pytest.raises(ValueError, match="unknown agent"):
        make_agent("clever")


def test_episode_gif_is_written_and_animated(tmp_path):
    env = gym.make(
        envs.ORDER_GIVEN_ID,
        assemblies=[box_table()],
        image_size=40,
        physics=False,
        render_mode="rgb_array",
        render_size=64,
    )
    result = run_episode(env, OracleAgent(), seed=0, record=True)
    path = episode_gif(result, tmp_path / "episode.gif")
    with Image.open(path) as gif:
        assert gif.n_frames >= 2
        assert gif.size[0] == 128
    with pytest.raises(ValueError, match="record=True"):
        episode_gif(run_episode(env, OracleAgent(), seed=0), tmp_path / "x.gif")


def test_rollout_command(tmp_path, capsys, furniture):
    gif = tmp_path / "oracle.gif"
    out = tmp_path / "summary.json"
    assert (
        main(
            [
                "rollout",
                "--agent",
                "oracle",
                "--category",
                "table",
                "--episodes",
                "2",
                "--no-physics",
                "--gif",
                str(gif),
                "--json",
                str(out),
                "--no-progress",
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "table_000000" in text and "mean of 2" in text
    summary = json.loads(out.read_text())
    assert summary["mean"]["pa"] == 1.0 and gif.exists()

    asm = generate("chair", 5)
    preds = tmp_path / "preds.json"
    preds.write_text(json.dumps({asm.id: {"order": asm.order, "poses": asm.poses.tolist()}}))
    assert (
        main(
            [
                "rollout",
                "--agent",
                "manual-pa",
                "--predictions",
                str(preds),
                "--category",
                "chair",
                "--seed",
                "5",
                "--episodes",
                "1",
                "--choose-order",
                "--no-physics",
                "--no-progress",
            ]
        )
        == 0
    )
    assert "chair_000005" in capsys.readouterr().out
    # Bad input: one line, exit status 2.
    assert main(["rollout", "--category", "sofa", "--no-progress"]) == 2
    assert main(["rollout", "--agent", "manual-pa", "--no-progress"]) == 2
    assert main(["rollout", "--agent", "manual-pa", "--predictions", str(tmp_path / "none.json")]) == 2
    assert main(["rollout", "--physics-modes", "jointed,wobbly", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "unknown category" in err and "needs --predictions" in err and "not found" in err
    assert "--physics-modes: unknown physics modes ['wobbly']" in err


def test_rollout_records_the_final_verdict():
    from assembly_sim.physics.verdict import RECORD_KEYS
    from envs.rollout import format_summary, rollout

    oracle = rollout("oracle", category="table", episodes=1, progress=False)
    rec = oracle["episodes"][0]
    assert set(RECORD_KEYS) <= set(rec), set(RECORD_KEYS) - set(rec)
    assert rec["plausible"] is True and rec["stable"] is True and rec["new_interpenetrating_pairs"] == 0
    assert rec["steps_unstable"] == 0 and rec["free_stable"] is None  # free mode not run
    random = rollout("random", category="table", episodes=2, progress=False)
    assert random["mean"]["steps_unstable"] > 0 and random["mean"]["plausible"] < 1.0
    assert random["mean"]["free_stable"] is None
    text = format_summary(random)
    assert "plausible" in text and "unstable steps" in text and "mean of 2" in text
    # The verdict's per-assembly columns, those of modes not run left out.
    assert "jointed stable" in text and "welded stable" in text and "free stable" not in text
