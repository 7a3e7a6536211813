"""``scripts/zero_shot_real.py``: the README's zero-shot commands on a parts tree, as one table."""

import subprocess
import sys
from pathlib import Path

from tests.common import box_table
from tests.test_datasets_parts_tree import write_cubes, write_product

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "zero_shot_real.py"


def test_the_zero_shot_table_beside_the_papers_and_resumed(tmp_path):
    tree = tmp_path / "tree"
    write_product(tree / "Chair" / "box", box_table())
    write_product(tree / "Table" / "lack", box_table())
    write_cubes(tree / "Chair" / "tall", 21)  # more parts than the model takes: left out, listed
    work = tmp_path / "work"

    def run() -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, str(SCRIPT), str(tree), "--work", str(work)],
                              capture_output=True, text=True, timeout=600)

    done = run()
    assert done.returncode == 0, done.stderr[-2000:]
    assert "21 parts exceed the configured maximum of 20" in done.stderr
    table = [line for line in done.stdout.splitlines() if line.startswith("| predicted")]
    assert [line.split(" | ")[1:3] for line in table] == [["chair", "1"], ["table", "1"], ["all", "2"]]
    assert table[0].endswith("| 0.425 / 0.035 | 0.50 / 0.10 |")
    assert table[1].endswith("| 0.497 / 0.158 | 0.65 / 0.30 |")
    predictions = work / "predictions_predicted.json"
    written = predictions.stat().st_mtime_ns
    again = run()
    assert again.returncode == 0 and predictions.stat().st_mtime_ns == written  # not predicted again
    assert [line for line in again.stdout.splitlines() if line.startswith("| predicted")] == table
