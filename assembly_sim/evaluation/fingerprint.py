"""What identifies the inputs of an evaluation, so that a resume never keeps results of other data.

Two levels:

- the run fingerprint in ``run.json``: a hash of the predictions (file hash, or the ``gt`` /
  ``noisy`` spec and seed), the dataset's ids, every option that changes results (all fields of
  :class:`~assembly_sim.evaluation.assess.EvalOptions`, nested dataclasses such as a physics
  config included) and the results format version. A rerun with another one is refused;
- per record, ``assembly_sha256``: a hash of the assembly it was computed from (part meshes,
  points, poses, groups, order, id, category), taken when the assembly is loaded for its
  evaluation. A resume loads each assembly already done and compares, so a dataset regenerated
  under the same ids is refused instead of silently resumed. That costs one load per finished
  assembly (about 1 ms for a procedural one), not an up-front load of the whole dataset.

Workers, executors, timeouts and the hull cache location do not change results and are not part
of either.
"""

from __future__ import annotations

import hashlib
import json
from typing import Any

import numpy as np

from assembly_sim.assembly import Assembly
from assembly_sim.evaluation.predictions import PredictionSource
from assembly_sim.jsonable import jsonable

# 2: records carry assembly_sha256.
RUN_VERSION = 2
DIGEST_KEY = "assembly_sha256"


def assembly_digest(assembly: Assembly) -> str:
    """SHA-256 of everything about ``assembly`` that an evaluation reads."""
    h = hashlib.sha256()
    meta = {"id": assembly.id, "category": assembly.category, "groups": assembly.groups,
            "order": [int(i) for i in assembly.order], "labels": [p.label for p in assembly.parts]}
    h.update(json.dumps(meta, sort_keys=True).encode("utf-8"))
    h.update(np.ascontiguousarray(assembly.poses, dtype=np.float64).tobytes())
    for part in assembly.parts:
        for array, dtype in ((part.vertices, np.float64), (part.faces, np.int64), (part.points, np.float32)):
            a = np.ascontiguousarray(array, dtype=dtype)
            h.update(np.array(a.shape, dtype=np.int64).tobytes())
            h.update(a.tobytes())
    return h.hexdigest()


def run_identity(source: PredictionSource, dataset: Any, options: Any) -> dict[str, Any]:
    """``{"fingerprint", "version", "predictions", "dataset_ids_sha256", "options"}`` for ``run.json``.

    ``options`` is any dataclass (or JSON-able value): every field of it enters the fingerprint.
    """
    ids_hash = hashlib.sha256("\n".join(dataset.ids).encode("utf-8")).hexdigest()
    body = {
        "version": RUN_VERSION,
        "predictions": source.fingerprint,
        "dataset_ids_sha256": ids_hash,
        "options": jsonable(options),
    }
    digest = hashlib.sha256(json.dumps(body, sort_keys=True).encode("utf-8")).hexdigest()
    return {"fingerprint": digest, **body}


def run_fingerprint(source: PredictionSource, dataset: Any, options: Any) -> str:
    """The fingerprint ``run.json`` records for these inputs: a rerun with the same one resumes."""
    return run_identity(source, dataset, options)["fingerprint"]
