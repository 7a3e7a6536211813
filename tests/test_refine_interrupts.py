"""Real SIGINT and SIGTERM to ``assembly-sim refine`` (the helpers and the standard of
``tests/test_interrupts.py``): the command exits within seconds with 130 / 143, keeps the
assemblies it finished, leaves no worker behind, and a rerun finishes from there.
"""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import pytest

from assembly_sim.datasets.generation import generate_dataset
from assembly_sim.predictions_file import read_predictions
from assembly_sim.refine.run import RECORDS, partial_dir
from tests.test_interrupts import STOP_WITHIN, interrupt, start, wait_until

# The run's processes are found through /proc and die with their parent by PR_SET_PDEATHSIG.
pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="needs Linux's /proc")


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("refine_signals") / "data"
    # Chairs and tables: seconds each (storage units take a minute on 2 cores).
    generate_dataset(root, ["chair", "table"], 1, 5, progress=False)
    return root


# Ctrl-C, to the whole process group (its worker too). SIGTERM takes the same path
# (assembly_sim.interrupt), tested with both signals in test_interrupts.py.
@pytest.mark.parametrize("signum", [signal.SIGINT])
def test_a_signal_stops_refine_within_seconds_and_a_rerun_resumes(data, tmp_path, signum):
    out = tmp_path / "refined.json"
    argv = ["refine", data, "--predictions", "noisy:0.02", "--out", out, "--no-progress"]
    proc, marker, env = start(argv, tmp_path)
    records = partial_dir(out) / RECORDS
    wait_until(proc, lambda: records.exists() and records.read_text().count("\n") >= 1, "a refined assembly")
    took, err = interrupt(proc, marker, signum)
    assert proc.returncode == 128 + signum, err
    assert took < STOP_WITHIN, f"took {took:.1f} s to stop"
    assert err.strip().splitlines()[-1].endswith("interrupted; finished work is kept, rerun to resume"), err
    kept = records.read_text().splitlines()
    assert len(kept) == 1 and not out.exists()
    again = subprocess.run([sys.executable, "-m", "assembly_sim.cli", *map(str, argv)], capture_output=True,
                           text=True, env=env, timeout=300)
    assert again.returncode == 0, again.stderr
    assert f"resuming: {len(kept)} assemblies already refined" in again.stderr
    assert len(read_predictions(out).predictions) == 2 and not partial_dir(out).exists()
