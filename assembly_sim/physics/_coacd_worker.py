"""Subprocess entry point that runs CoACD, isolated from the caller.

CoACD can abort the whole process on a bad mesh, so :mod:`assembly_sim.physics.collision` runs it
here: ``python -m assembly_sim.physics._coacd_worker IN.npz OUT_DIR PARAMS_JSON PARENT_PID``.
``IN.npz`` holds meshes ``v0, f0, v1, f1, ...``; each result is written to ``OUT_DIR/<k>.npz`` as
soon as it is done, so a crash on mesh k keeps the results before it. The process ignores SIGINT
and dies with its parent (:func:`assembly_sim.interrupt.child_setup`): the parent decides when it
stops. What it writes to stderr is shown by the parent when the decomposition fails.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np


def main(argv: list[str]) -> int:
    """Decompose every mesh of ``argv[0]`` into ``argv[1]`` with CoACD parameters ``argv[2]`` (JSON)."""
    import coacd

    from assembly_sim import atomic_io

    src, out_dir, params = Path(argv[0]), Path(argv[1]), json.loads(argv[2])
    coacd.set_log_level("error")
    with np.load(src, allow_pickle=False) as data:
        n = int(data["count"])
        meshes = [(data[f"v{k}"], data[f"f{k}"]) for k in range(n)]
    for k, (v, f) in enumerate(meshes):
        parts = coacd.run_coacd(coacd.Mesh(np.asarray(v, np.float64), np.asarray(f, np.int64)), **params)
        arrays = {"count": np.array(len(parts))}
        for h, (hv, hf) in enumerate(parts):
            arrays[f"v{h}"] = np.asarray(hv, dtype=np.float64)
            arrays[f"f{h}"] = np.asarray(hf, dtype=np.int64)
        atomic_io.save_npz(out_dir / f"{k}.npz", **arrays)
    return 0


if __name__ == "__main__":
    from assembly_sim.interrupt import child_setup

    if len(sys.argv) > 4:
        child_setup(int(sys.argv[4]))
    sys.exit(main(sys.argv[1:4]))
