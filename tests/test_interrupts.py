"""Real SIGINT and SIGTERM to long CLI commands (decompose, evaluate, render, demo).

Each command runs as a subprocess in its own session; every process of the run (the command, its
worker processes, their CoACD subprocesses) carries a marker in its environment, so the test can
see which are alive. For decompose and evaluate the signal is sent once a CoACD subprocess runs
on a mesh that takes it seconds (a torus) and at least one piece of work is finished; for render
and demo once the first manual or record is written and many remain. So the run cannot have
finished first, and the test waits for states, never for a guessed time.

SIGINT goes to the whole process group, as Ctrl-C in a terminal does; SIGTERM only to the
command, as ``kill PID`` or a job scheduler does. Either way the command must exit within a few
seconds with 130 / 143, keep its finished work, leave no process behind, and a rerun must finish.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest
import trimesh

from assembly_sim import build_assembly
from assembly_sim.datasets import folder
from tests.common import box_stack

# The processes of a run are found through /proc, and a child's death with its parent is Linux's
# PR_SET_PDEATHSIG: elsewhere these tests cannot see what they check.
pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="needs Linux's /proc")

STOP_WITHIN = 5.0  # seconds from the signal to the exit
START_WITHIN = 120.0  # seconds until the run reaches the state it is interrupted in


def torus_on_plinth(assembly_id: str):
    """A torus (CoACD takes seconds on it) lying on a box."""
    plinth = trimesh.creation.box((0.9, 0.9, 0.1))
    plinth.apply_translation((0, 0, 0.05))
    ring = trimesh.creation.torus(major_radius=0.3, minor_radius=0.1, major_sections=24, minor_sections=12)
    ring.apply_translation((0, 0, 0.2))
    meshes = [(plinth.vertices, plinth.faces), (ring.vertices, ring.faces)]
    return build_assembly(assembly_id, "storage", meshes, ["plinth", "ring"])


@pytest.fixture(scope="module")
def slow_data(tmp_path_factory) -> Path:
    """A box stack (convex: no CoACD), then two assemblies sharing one torus."""
    root = tmp_path_factory.mktemp("interrupts") / "data"
    asms = [box_stack(2), torus_on_plinth("ring_a"), torus_on_plinth("ring_b")]
    for a in asms:
        folder.save_assembly(a, root / a.id)
    folder.write_index(root, [folder.index_entry(a, a.id) for a in asms])
    return root


def alive(marker: str) -> dict[int, str]:
    """The live processes whose environment holds ``marker``: {pid: command line}."""
    found = {}
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            if marker.encode() in (proc / "environ").read_bytes():
                cmdline = (proc / "cmdline").read_bytes().replace(b"\0", b" ")
                found[int(proc.name)] = cmdline.decode(errors="replace")
        except OSError:
            continue  # gone, a zombie, or not ours
    return found


def coacd_running(marker: str) -> bool:
    return any("_coacd_worker" in c for c in alive(marker).values())


def start(argv: list[str], tmp_path: Path) -> tuple[subprocess.Popen, str, dict]:
    tag = uuid.uuid4().hex
    marker = f"ASSEMBLY_SIM_TEST_RUN={tag}"
    env = {**os.environ, "ASSEMBLY_SIM_TEST_RUN": tag, "ASSEMBLY_SIM_CACHE": str(tmp_path / "default-cache")}
    cmd = [sys.executable, "-m", "assembly_sim.cli", *map(str, argv)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                            start_new_session=True)
    return proc, marker, env


def wait_until(proc: subprocess.Popen, condition, what: str) -> None:
    deadline = time.monotonic() + START_WITHIN
    while not condition():
        if proc.poll() is not None:
            out, err = proc.communicate()
            pytest.fail(f"the run ended (status {proc.returncode}) before {what}:\n{err}")
        if time.monotonic() > deadline:
            proc.kill()
            pytest.fail(f"no {what} within {START_WITHIN} s")
        time.sleep(0.02)


def interrupt(proc: subprocess.Popen, marker: str, signum: int) -> tuple[float, str]:
    """Send ``signum`` (SIGINT to the group, SIGTERM to the command); returns (seconds to exit, stderr)."""
    t0 = time.monotonic()
    if signum == signal.SIGINT:
        os.killpg(proc.pid, signal.SIGINT)
    else:
        proc.send_signal(signal.SIGTERM)
    try:
        _, err = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        pytest.fail("the run did not stop within 60 s of the signal")
    took = time.monotonic() - t0
    deadline = time.monotonic() + 3  # the kernel delivers a parent-death signal asynchronously
    while alive(marker) and time.monotonic() < deadline:
        time.sleep(0.05)
    left = alive(marker)
    for pid in left:  # do not let a failure leave them running
        os.kill(pid, signal.SIGKILL)
    assert not left, f"processes left behind: {list(left.values())}"
    return took, err


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_decompose_stops_within_seconds_keeps_the_cache_and_resumes(slow_data, tmp_path, signum):
    cache = tmp_path / "hulls"
    argv = ["decompose", slow_data, "--cache", cache, "--no-progress"]
    proc, marker, env = start(argv, tmp_path)
    wait_until(proc, lambda: coacd_running(marker), "CoACD subprocess")
    took, err = interrupt(proc, marker, signum)
    assert proc.returncode == 128 + signum, err
    assert took < STOP_WITHIN, f"took {took:.1f} s to stop"
    assert err.strip().splitlines()[-1].endswith("interrupted; finished work is kept, rerun to resume"), err
    assert "Traceback" not in err, err
    kept = sorted(p.name for p in cache.glob("??/*.npz"))
    assert len(kept) == 1  # the box stack's cube, decomposed before the signal
    if signum == signal.SIGTERM:
        return  # the rerun is the same as after SIGINT
    again = subprocess.run([sys.executable, "-m", "assembly_sim.cli", *map(str, argv)], capture_output=True,
                           text=True, env=env, timeout=300)
    assert again.returncode == 0, again.stderr
    assert "coacd 1" in again.stdout, again.stdout  # the torus, which the signal stopped
    assert set(kept) < {p.name for p in cache.glob("??/*.npz")}


@pytest.mark.parametrize("signum, workers", [(signal.SIGINT, 1), (signal.SIGTERM, 2)],
                         ids=["SIGINT", "SIGTERM"])
def test_evaluate_stops_within_seconds_keeps_its_records_and_resumes(slow_data, tmp_path, signum, workers):
    out = tmp_path / "ev"
    argv = ["evaluate", slow_data, "--predictions", "gt", "--out", out, "--settle-seconds", "0.2",
            "--workers", workers, "--cache", tmp_path / "hulls", "--no-progress"]
    proc, marker, env = start(argv, tmp_path)
    results = out / "results.jsonl"

    def one_record_and_coacd_running() -> bool:
        return results.exists() and results.read_text().count("\n") >= 1 and coacd_running(marker)

    wait_until(proc, one_record_and_coacd_running, "a finished record while CoACD runs")
    took, err = interrupt(proc, marker, signum)
    assert proc.returncode == 128 + signum, err
    assert took < STOP_WITHIN, f"took {took:.1f} s to stop"
    assert err.strip().splitlines()[-1].endswith("interrupted; finished work is kept, rerun to resume"), err
    assert "Traceback" not in err, err
    kept = results.read_text().splitlines()
    assert [json.loads(line)["id"] for line in kept] == ["stack2"]
    assert json.loads((out / "summary.json").read_text())["n_evaluated"] == 1
    assert not (tmp_path / "default-cache").exists()  # --cache is the cache the workers use
    if signum == signal.SIGTERM:
        return
    again = subprocess.run([sys.executable, "-m", "assembly_sim.cli", *map(str, argv)], capture_output=True,
                           text=True, env=env, timeout=300)
    assert again.returncode == 0, again.stderr
    lines = results.read_text().splitlines()
    assert lines[:1] == kept
    assert sorted(json.loads(line)["id"] for line in lines) == ["ring_a", "ring_b", "stack2"]


@pytest.fixture(scope="module")
def many_data(tmp_path_factory) -> Path:
    """14 procedural assemblies per category: rendering them all takes seconds."""
    from assembly_sim.datasets.generation import generate_dataset
    from assembly_sim.datasets.procedural import CATEGORIES

    root = tmp_path_factory.mktemp("interrupts") / "many"
    generate_dataset(root, CATEGORIES, 14, 0, progress=False)
    return root


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_render_stops_within_seconds_keeps_finished_manuals_and_resumes(many_data, tmp_path, signum):
    data = tmp_path / "data"
    shutil.copytree(many_data, data)
    argv = ["render", data, "--no-progress"]
    proc, marker, env = start(argv, tmp_path)
    wait_until(proc, lambda: any(data.glob("*/manual/manual.json")), "a finished manual")
    took, err = interrupt(proc, marker, signum)
    assert proc.returncode == 128 + signum, err
    assert took < STOP_WITHIN, f"took {took:.1f} s to stop"
    assert err.strip().splitlines()[-1].endswith("interrupted; finished work is kept, rerun to resume"), err
    total = len(list(data.glob("*/assembly.json")))
    done = len(list(data.glob("*/manual/manual.json")))
    assert 1 <= done < total
    again = subprocess.run([sys.executable, "-m", "assembly_sim.cli", *map(str, argv)], capture_output=True,
                           text=True, env=env, timeout=300)
    assert again.returncode == 0, again.stderr
    assert f"{total - done} rendered, {done} already present" in again.stdout


def test_demo_stops_within_seconds_in_its_evaluation_and_a_rerun_resumes(tmp_path):
    from assembly_sim.datasets.procedural import CATEGORIES

    total = len(CATEGORIES)
    out = tmp_path / "demo"
    # Training seeds: their predictions refine in seconds (the held-out demo seeds take minutes on
    # 2 cores, and the demo refines before it evaluates).
    argv = ["demo", "--count", "1", "--seed", "1", "--out", out, "--no-progress"]
    proc, marker, env = start(argv, tmp_path)
    results = out / "evaluation" / "results.jsonl"
    wait_until(proc, lambda: results.exists() and results.read_text().count("\n") >= 1, "a record")
    took, err = interrupt(proc, marker, signal.SIGTERM)
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert took < STOP_WITHIN, f"took {took:.1f} s to stop"
    assert err.strip().splitlines()[-1].endswith("interrupted; finished work is kept, rerun to resume"), err
    kept = results.read_text().splitlines()
    assert 1 <= len(kept) < total
    again = subprocess.run([sys.executable, "-m", "assembly_sim.cli", *map(str, argv)], capture_output=True,
                           text=True, env=env, timeout=600)
    assert again.returncode == 0, again.stderr
    assert "resuming" in again.stderr and results.read_text().splitlines()[: len(kept)] == kept
    assert len(results.read_text().splitlines()) == total and (out / "evaluation" / "report.html").exists()


def test_a_signal_in_a_deferred_block_is_raised_as_the_block_ends():
    from assembly_sim import interrupt

    done = []
    with pytest.raises(interrupt.Interrupted) as info, interrupt.handle_signals():
        with interrupt.deferred():
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.05)  # the handler has run by now; the block goes on
            done.append("rest of the block")
        done.append("after the block")  # never reached
    assert done == ["rest of the block"] and info.value.exit_status == 143
    assert interrupt.stop_requested()  # threads of the interrupted work still see it
    interrupt.clear_stop()
    with pytest.raises(interrupt.Interrupted) as info, interrupt.handle_signals():
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(1)
    assert info.value.exit_status == 130
    interrupt.clear_stop()
