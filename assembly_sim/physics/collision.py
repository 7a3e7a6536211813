"""Collision geometry: CoACD convex decomposition with a content-addressed on-disk cache.

- :func:`decompose_mesh` / :func:`decompose_meshes`: a part mesh -> convex hulls. The hulls only
  serve the broadphase and the free-settling simulation (the judge's geometry is the surface), so
  they are as cheap as that allows (:func:`simple_hulls`): a near-convex part (its surface within
  ``NEAR_CONVEX`` of its diagonal from its convex hull's boundary: a plank, a panel with a
  shallow groove, a tube; 252 of the 260 real IKEA parts) is its own hull; a part made of
  near-convex pieces (a frame of separate bars; 3 more) gets one hull per piece; only the rest
  (5 real parts) goes to CoACD, with settings measured for that use (``COACD_PARAMS``). CoACD
  runs in subprocesses (one per core for several meshes) with a timeout (it can abort the
  process on a bad mesh). A failure falls back to the mesh's convex hull with a warning that
  says why (a timeout, or how the subprocess died and the last line it wrote to stderr), never
  an exception.
- :class:`HullCache`: hulls cached on disk under a key that hashes (mesh vertex and face bytes,
  CoACD parameters, cache format version). Entries are ``.npz`` (no pickle) written atomically,
  so worker processes can fill one cache at once; a corrupt or truncated entry (unreadable,
  wrong key, checksum mismatch) is recomputed. Next to each entry the cache writes the OBJ
  PyBullet loads (one ``o`` group per hull). A fallback hull is used for the run that made it
  (kept in memory) but never written to disk, so a later run tries CoACD again.

The CoACD subprocess dies with the process that started it and is killed on SIGINT or SIGTERM
(:mod:`assembly_sim.interrupt`): an interrupted decomposition leaves no process behind.

Every hull is ``(V (k, 3) float64, F (m, 3) int64)`` in the part's canonical frame, faces wound
outwards.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import tempfile
import threading
import warnings
from collections import Counter, OrderedDict
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from assembly_sim import atomic_io
from assembly_sim.interrupt import ChildResult, run_child
from assembly_sim.physics.config import COACD_DEFAULTS, PhysicsConfig
from assembly_sim.physics.shape import Hull, clean_hull, hulls_key, obj_text

if TYPE_CHECKING:
    from assembly_sim.assembly import Assembly, Part

CACHE_VERSION = 2
COACD_PARAMS = COACD_DEFAULTS
DEFAULT_TIMEOUT = 120.0
NEAR_CONVEX = PhysicsConfig.near_convex
MAX_PIECE_HULLS = PhysicsConfig.max_piece_hulls
_MEMORY_SIZE = 4096


def default_cache_root() -> Path:
    """``$ASSEMBLY_SIM_CACHE`` if set, else ``~/.cache/assembly-sim/coacd``."""
    env = os.environ.get("ASSEMBLY_SIM_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "assembly-sim" / "coacd"


def convex_hull_of(vertices: np.ndarray) -> Hull:
    """Convex hull of a point set ``(V, 3)``; a flat set is thickened by 1e-4 so it has volume."""
    hull = clean_hull(vertices)
    if hull is not None:
        return hull
    pts = np.asarray(vertices, dtype=np.float64)
    centred = pts - pts.mean(axis=0)
    normal = np.linalg.svd(centred, full_matrices=False)[2][-1]
    hull = clean_hull(np.concatenate([pts + 1e-4 * normal, pts - 1e-4 * normal]))
    if hull is None:
        raise ValueError("mesh has no extent: cannot build a collision hull")
    return hull


def concavity(vertices: np.ndarray, faces: np.ndarray, points: np.ndarray | None = None) -> float:
    """Largest distance of a mesh's surface (``points``, default its vertices) from its convex
    hull's boundary, over the mesh's bounding-box diagonal (0 for a convex mesh). Needs no
    closed mesh."""
    import igl

    v = np.asarray(vertices, dtype=np.float64)
    hull = clean_hull(v)
    diag = float(np.linalg.norm(v.max(axis=0) - v.min(axis=0)))
    if hull is None or diag == 0.0:
        return 0.0  # flat or degenerate: nothing to decompose
    pts = v if points is None else np.asarray(points, dtype=np.float64)
    d2, _, _ = igl.point_mesh_squared_distance(pts, hull[0], hull[1])
    return float(np.sqrt(d2.max())) / diag


def simple_hulls(
    vertices: np.ndarray,
    faces: np.ndarray,
    near_convex: float = NEAR_CONVEX,
    max_pieces: int = MAX_PIECE_HULLS,
) -> tuple[list[Hull], str] | None:
    """The hulls of a mesh that needs no CoACD, or None.

    ``"convex"``: the mesh's surface (its repaired surface samples) lies within ``near_convex``
    of its diagonal from its convex hull's boundary. ``"pieces"``: it is made of at most
    ``max_pieces`` connected pieces that are each near-convex in that sense (relative to the
    whole mesh's diagonal): one hull per piece.
    """
    from assembly_sim.physics.surface import part_surface, repair_mesh

    surface = part_surface(vertices, faces)
    if concavity(surface.vertices, surface.faces, surface.points) <= near_convex:
        return [convex_hull_of(vertices)], "convex"  # the input's own vertices: the same hull as ever
    pieces = repair_mesh(vertices, faces).split(only_watertight=False)
    if not 1 < len(pieces) <= max_pieces:
        return None
    diag = float(np.linalg.norm(surface.hi - surface.lo))
    hulls = []
    for piece in pieces:
        v = np.asarray(piece.vertices, dtype=np.float64)
        samples = np.concatenate([v, piece.sample(200, seed=0)]) if piece.area > 0 else v
        own = float(np.linalg.norm(v.max(axis=0) - v.min(axis=0)))
        if concavity(v, piece.faces, samples) * own > near_convex * diag:
            return None
        hulls.append(convex_hull_of(v))
    return hulls, "pieces"


def _run_coacd_subprocess(
    meshes: list[tuple[np.ndarray, np.ndarray]], params: dict[str, Any], timeout: float
) -> tuple[list[list[Hull] | None], ChildResult]:
    """CoACD on each mesh in one isolated subprocess: per mesh its hulls, or None if it did not
    finish; and how the subprocess ended."""
    results: list[list[Hull] | None] = [None] * len(meshes)
    with tempfile.TemporaryDirectory(prefix="assembly-sim-coacd-") as tmp:
        src = Path(tmp) / "in.npz"
        arrays: dict[str, np.ndarray] = {"count": np.array(len(meshes))}
        for k, (v, f) in enumerate(meshes):
            arrays[f"v{k}"] = np.asarray(v, dtype=np.float64)
            arrays[f"f{k}"] = np.asarray(f, dtype=np.int64)
        atomic_io.save_npz(src, **arrays)
        cmd = [sys.executable, "-m", "assembly_sim.physics._coacd_worker", str(src), tmp, json.dumps(params),
               str(os.getpid())]
        ended = run_child(cmd, timeout)  # after a timeout, whatever finished before it is kept
        for k in range(len(meshes)):
            out = Path(tmp) / f"{k}.npz"
            if not out.exists():
                continue
            try:
                with np.load(out, allow_pickle=False) as data:
                    raw = [(data[f"v{h}"], data[f"f{h}"]) for h in range(int(data["count"]))]
            except (OSError, ValueError, KeyError, EOFError):
                continue
            hulls = [c for c in (clean_hull(v) for v, _ in raw) if c is not None]
            results[k] = hulls or None
    return results, ended


def _run_coacd_parallel(
    meshes: list[tuple[np.ndarray, np.ndarray]], params: dict[str, Any], timeout: float
) -> tuple[list[list[Hull] | None], dict[int, str]]:
    """CoACD on ``meshes`` in up to one subprocess per core, largest meshes dealt out first:
    per mesh its hulls or None, and why each None ended."""
    jobs = max(1, min(len(meshes), os.cpu_count() or 1))
    order = sorted(range(len(meshes)), key=lambda k: -len(meshes[k][1]))
    shares = [order[j::jobs] for j in range(jobs)]
    got: list[list[Hull] | None] = [None] * len(meshes)
    why: dict[int, str] = {}

    def run(share: list[int]) -> None:
        hulls, ended = _run_coacd_subprocess([meshes[k] for k in share], params, timeout * len(share))
        for k, h in zip(share, hulls, strict=True):
            if h is None and len(share) > 1:  # retried alone, so one bad mesh cannot cost the others
                (h,), ended = _run_coacd_subprocess([meshes[k]], params, timeout)
            got[k] = h
            if h is None:
                why[k] = ended.reason(timeout)

    if jobs == 1:
        run(shares[0])
    else:
        with ThreadPoolExecutor(max_workers=jobs) as pool:
            for fut in [pool.submit(run, share) for share in shares]:
                fut.result()
    return got, why


def decompose_meshes(
    meshes: list[tuple[np.ndarray, np.ndarray]],
    params: dict[str, Any] | None = None,
    timeout: float = DEFAULT_TIMEOUT,
    near_convex: float = NEAR_CONVEX,
    max_pieces: int = MAX_PIECE_HULLS,
) -> list[tuple[list[Hull], str]]:
    """Convex decomposition of several meshes, each ``(V (n, 3), F (m, 3))``.

    Meshes :func:`simple_hulls` settles (with ``near_convex``, ``max_pieces``) need no CoACD. The
    others go to CoACD, spread over one subprocess per core (``timeout`` seconds per mesh); if a
    subprocess dies, each of its unfinished meshes is retried alone so one bad mesh cannot cost
    the others; a mesh CoACD still fails on gets its convex hull and a warning saying why. A stop request
    (:mod:`assembly_sim.interrupt`) raises :class:`~assembly_sim.interrupt.Interrupted` instead
    of retrying.

    Returns:
        per mesh ``(hulls, method)``, method one of ``"convex"``, ``"pieces"``, ``"coacd"``,
        ``"fallback"``.
    """
    params = {**COACD_PARAMS, **(params or {})}
    out: list[tuple[list[Hull], str] | None] = [None] * len(meshes)
    todo = []
    for k, (v, f) in enumerate(meshes):
        simple = simple_hulls(v, f, near_convex, max_pieces)
        if simple is not None:
            out[k] = simple
        else:
            todo.append(k)
    if todo:
        got, why = _run_coacd_parallel([meshes[k] for k in todo], params, timeout)
        for i, k in enumerate(todo):
            hulls = got[i]
            if hulls is None:
                warnings.warn(
                    f"CoACD failed on a mesh ({len(meshes[k][1])} faces): {why[i]}; using its convex "
                    "hull for this run (not cached: a later run tries CoACD again)",
                    RuntimeWarning,
                    stacklevel=2,
                )
                out[k] = ([convex_hull_of(meshes[k][0])], "fallback")
            else:
                out[k] = (hulls, "coacd")
    return [o for o in out if o is not None]


def decompose_mesh(
    vertices: np.ndarray,
    faces: np.ndarray,
    params: dict[str, Any] | None = None,
    timeout: float = DEFAULT_TIMEOUT,
) -> list[Hull]:
    """Convex hulls of one mesh ``(V (n, 3), F (m, 3))`` (see :func:`decompose_meshes`)."""
    return decompose_meshes([(vertices, faces)], params, timeout)[0][0]


def _hull_checksum(hulls: list[Hull]) -> str:
    return hulls_key(hulls)


class HullCache:
    """Convex hulls per part mesh, cached on disk and in memory.

    Args:
        root: cache folder (default :func:`default_cache_root`). Created on first write; when it
            cannot be written the hulls are still returned (with a warning) and kept in memory.
        params: CoACD parameters overriding :data:`COACD_PARAMS` (they are part of the key).
        timeout: seconds CoACD may spend on one mesh.
        near_convex, max_pieces: the rules that spare CoACD (:func:`simple_hulls`; part of the key).
    """

    def __init__(
        self,
        root: str | Path | None = None,
        params: dict[str, Any] | None = None,
        timeout: float = DEFAULT_TIMEOUT,
        near_convex: float = NEAR_CONVEX,
        max_pieces: int = MAX_PIECE_HULLS,
    ) -> None:
        self.root = Path(root) if root is not None else default_cache_root()
        self.params = {**COACD_PARAMS, **(params or {})}
        self.near_convex = float(near_convex)
        self.max_pieces = int(max_pieces)
        self.timeout = float(timeout)
        self.hits = 0
        self.misses = 0
        self.methods: Counter[str] = Counter()
        self._memory: OrderedDict[str, list[Hull]] = OrderedDict()
        self._lock = threading.Lock()
        self._inflight: dict[str, threading.Event] = {}
        self._write_warned = False

    @classmethod
    def for_config(cls, config: PhysicsConfig, root: str | Path | None = None, **kw: Any) -> HullCache:
        """The cache of the hull settings of ``config`` (CoACD parameters, near-convex rules)."""
        return cls(root, config.coacd, near_convex=config.near_convex, max_pieces=config.max_piece_hulls,
                   **kw)

    def matches(self, config: PhysicsConfig) -> bool:
        """Whether this cache makes the hulls ``config`` asks for."""
        return (self.params == {**COACD_PARAMS, **config.coacd} and self.near_convex == config.near_convex
                and self.max_pieces == config.max_piece_hulls)

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_memory"] = OrderedDict()  # workers refill from disk; keeps pickles small
        del state["_lock"], state["_inflight"]
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._lock = threading.Lock()
        self._inflight = {}

    @property
    def obj_dir(self) -> Path:
        """Folder of the OBJ files PyBullet loads."""
        return self.root / "obj"

    def key(self, vertices: np.ndarray, faces: np.ndarray) -> str:
        """Cache key: hash of (vertex and face bytes, CoACD parameters and the near-convex rules,
        cache format version)."""
        v = np.ascontiguousarray(vertices, dtype=np.float64)
        f = np.ascontiguousarray(faces, dtype=np.int64)
        h = hashlib.sha256()
        h.update(f"assembly-sim-hulls-v{CACHE_VERSION}".encode())
        # The rules that spare CoACD decide the hulls too.
        rules = {"near_convex": self.near_convex, "max_piece_hulls": self.max_pieces}
        h.update(json.dumps({**self.params, **rules}, sort_keys=True).encode())
        h.update(np.array(v.shape + f.shape, dtype=np.int64).tobytes())
        h.update(v.tobytes())
        h.update(f.tobytes())
        return h.hexdigest()

    def entry_path(self, key: str) -> Path:
        """Where the entry of ``key`` lives on disk."""
        return self.root / key[:2] / f"{key}.npz"

    def _load(self, key: str) -> list[Hull] | None:
        path = self.entry_path(key)
        if not path.is_file():
            return None
        try:
            with np.load(path, allow_pickle=False) as data:
                if int(data["version"]) != CACHE_VERSION or str(data["key"]) != key:
                    return None
                if str(data["method"]) == "fallback":  # written by an older version: retry CoACD
                    return None
                hulls = [
                    (np.asarray(data[f"v{h}"], np.float64), np.asarray(data[f"f{h}"], np.int64))
                    for h in range(int(data["count"]))
                ]
                if not hulls or str(data["checksum"]) != _hull_checksum(hulls):
                    return None
        except Exception:  # any damage (truncated zip, bad header, missing array) means recompute
            return None
        return hulls

    def _store(self, key: str, hulls: list[Hull], method: str) -> None:
        if method == "fallback":
            return  # a stand-in for this run only, never served as the real decomposition
        arrays: dict[str, np.ndarray] = {
            "version": np.array(CACHE_VERSION),
            "key": np.array(key),
            "method": np.array(method),
            "count": np.array(len(hulls)),
            "checksum": np.array(_hull_checksum(hulls)),
        }
        for h, (v, f) in enumerate(hulls):
            arrays[f"v{h}"] = v
            arrays[f"f{h}"] = f
        try:
            atomic_io.save_npz(self.entry_path(key), **arrays)
            obj = self.obj_dir / f"{hulls_key(hulls)}.obj"
            if not obj.is_file():
                atomic_io.write_text(obj, obj_text(hulls))
        except OSError as err:
            if not self._write_warned:
                warnings.warn(f"{self.root}: cannot write the hull cache ({err}); keeping hulls in memory",
                              RuntimeWarning, stacklevel=3)
                self._write_warned = True

    def _remember(self, key: str, hulls: list[Hull]) -> None:
        with self._lock:
            self._memory[key] = hulls
            if len(self._memory) > _MEMORY_SIZE:
                self._memory.popitem(last=False)

    def lookup(self, key: str) -> list[Hull] | None:
        """Hulls cached under ``key`` (memory, then disk), or None; never runs CoACD."""
        with self._lock:
            hulls = self._memory.get(key)
        if hulls is None:
            hulls = self._load(key)
            if hulls is not None:
                self._remember(key, hulls)
        return hulls

    def meshes_hulls(self, meshes: list[tuple[np.ndarray, np.ndarray]]) -> list[list[Hull]]:
        """Hulls of several meshes; identical meshes are decomposed once, misses in one batch.

        Thread-safe: a mesh another thread of this cache is decomposing is waited for, not redone.
        """
        keys = [self.key(v, f) for v, f in meshes]
        found: dict[str, list[Hull]] = {}
        missing: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        waiting: dict[str, threading.Event] = {}
        for key, mesh in zip(keys, meshes, strict=True):
            if key in found or key in missing or key in waiting:
                continue
            hulls = self.lookup(key)
            if hulls is not None:
                found[key] = hulls
                continue
            with self._lock:
                event = self._inflight.get(key)
                if event is None:
                    self._inflight[key] = threading.Event()
                    missing[key] = mesh
                else:
                    waiting[key] = event
        with self._lock:
            self.hits += len(found) + len(waiting)
            self.misses += len(missing)
        try:
            if missing:
                results = decompose_meshes(list(missing.values()), self.params, self.timeout,
                                           self.near_convex, self.max_pieces)
                for key, (hulls, method) in zip(missing, results, strict=True):
                    self._store(key, hulls, method)
                    self._remember(key, hulls)
                    with self._lock:
                        self.methods[method] += 1
                    found[key] = hulls
        finally:
            with self._lock:
                for key in missing:
                    self._inflight.pop(key).set()
        for key, event in waiting.items():
            event.wait()
            hulls = self.lookup(key)
            found[key] = hulls if hulls is not None else self.meshes_hulls([meshes[keys.index(key)]])[0]
        return [found[k] for k in keys]

    def mesh_hulls(self, vertices: np.ndarray, faces: np.ndarray) -> list[Hull]:
        """Convex hulls of one mesh ``(V (n, 3), F (m, 3))``, from the cache when possible."""
        return self.meshes_hulls([(vertices, faces)])[0]

    def part_hulls(self, part: Part) -> list[Hull]:
        """Convex hulls of ``part`` in its canonical frame."""
        return self.mesh_hulls(part.vertices, part.faces)

    def assembly_hulls(self, assembly: Assembly) -> list[list[Hull]]:
        """Per part convex hulls; identical part geometry is decomposed once."""
        return self.meshes_hulls([(p.vertices, p.faces) for p in assembly.parts])


def decompose_dataset(
    dataset: Any, cache: HullCache | None = None, workers: int = 1, progress: bool = True
) -> dict[str, Any]:
    """Fill ``cache`` with the hulls of every part of ``dataset`` (``len(ds)``, ``ds.ids``, ``ds[i]``).

    CoACD already runs in subprocesses, so ``workers`` threads keep that many decompositions
    going at once. An assembly that cannot be loaded is reported, not fatal. On Ctrl-C the
    assemblies not started yet are dropped (what is cached stays), so the interrupt is prompt.

    Returns:
        ``{"assemblies", "parts", "hits", "misses", "methods": {method: count}, "failed": [(id, error)],
        "input_errors": [ids of failed assemblies whose files could not be read]}``
    """
    from tqdm import tqdm

    from assembly_sim.errors import UserError

    cache = cache if cache is not None else HullCache()
    failed: list[tuple[str, str]] = []
    input_errors: list[str] = []
    parts = 0

    def one(i: int) -> int:
        return len(cache.assembly_hulls(dataset[i]))

    ids = list(dataset.ids)
    bar = tqdm(total=len(ids), desc="decompose", unit="assembly", disable=not progress)
    pool = ThreadPoolExecutor(max_workers=max(1, int(workers)))
    try:
        futures = {pool.submit(one, i): ids[i] for i in range(len(ids))}
        for fut in as_completed(futures):
            try:
                parts += fut.result()
            except UserError as err:
                failed.append((futures[fut], str(err)))
                input_errors.append(futures[fut])
            except Exception as err:  # a broken assembly is reported; the others still get cached
                failed.append((futures[fut], str(err)))
            bar.update(1)
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)  # the default waits for every queued assembly
        raise
    finally:
        bar.close()
    pool.shutdown(wait=True)
    return {
        "assemblies": len(ids),
        "parts": parts,
        "hits": cache.hits,
        "misses": cache.misses,
        "methods": dict(cache.methods),
        "failed": sorted(failed),
        "input_errors": sorted(input_errors),
    }
