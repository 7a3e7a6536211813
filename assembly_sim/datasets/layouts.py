"""Readers for the public dataset layouts users already have (read-only).

- **Manual-PA release** (``data/<id>/meta.json``, ``poses.json``, ``order.json``,
  ``point_clouds_normalized/<part>.ply``, ``objs_normalized/<part>.obj``): parts are stored
  normalised; ``poses.json`` maps ``view -> step -> part -> [tx, ty, tz, qw, qx, qy, qz]`` in the
  Y-up camera frame. The assembled shape is the last step of view 0 (or ``part_to_shape_matrix``
  from ``meta.json`` when present). ``similar_parts`` gives the groups, ``order.json`` the order.
- **IKEA-Manual** (``main_data.json`` + ``parts/<Category>/<name>/NN.obj``): part meshes are in
  their assembled, Y-up placement. ``geometric_equivalence_relation`` gives the groups; the order
  follows the paper's rule (the authors regenerate manuals for IKEA-Manual with it); connection
  relations, steps and the assembly tree are kept in ``metadata``.

Both convert Y-up to the project's Z-up frame with ``(x, y, z) -> (x, -z, y)`` and then go
through :func:`assembly_sim.assembly.build_assembly`, which applies every other convention.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from assembly_sim import pose as P
from assembly_sim.assembly import Assembly, build_assembly
from assembly_sim.datasets.dataset import Dataset, read_json
from assembly_sim.datasets.ids import check_id, derived_id
from assembly_sim.errors import UserError
from assembly_sim.geometry.obj import read_obj

Y_UP_TO_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def read_part_obj(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """A part's ``(vertices, faces)``; a missing, unreadable or malformed OBJ raises :class:`UserError`."""
    try:
        return read_obj(path)
    except FileNotFoundError:
        raise UserError("file not found", path) from None
    except ValueError as err:
        raise UserError(f"malformed OBJ ({err})", path) from None
    except OSError as err:  # a folder in its place, no permission
        raise UserError(f"unreadable OBJ ({err.strerror or err})", path) from None


def read_ply_points(path: Path) -> np.ndarray:
    """Vertex positions ``(P, 3)`` of a PLY file (ASCII or binary, via trimesh)."""
    import trimesh

    try:
        cloud = trimesh.load(path, file_type="ply", process=False)
        pts = np.asarray(cloud.vertices, dtype=np.float64)
    except FileNotFoundError:
        raise UserError("file not found", path) from None
    except Exception as err:  # trimesh raises many types on bad files
        raise UserError(f"unreadable PLY ({err})", path) from None
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0:
        raise UserError("PLY has no vertices", path)
    return pts


def build_checked(asm_id: str, category: str, meshes, where: Path, max_parts: int, **kw) -> Assembly:
    """:func:`build_assembly`, its complaints (part count, bad meshes) a :class:`UserError` on ``where``."""
    if len(meshes) > max_parts:
        raise UserError(f"{len(meshes)} parts exceed the configured maximum of {max_parts}", where)
    try:
        return build_assembly(asm_id, category, meshes, max_parts=max_parts, **kw)
    except ValueError as err:
        raise UserError(str(err), where) from None


def load_manualpa_shape(shape_dir: Path, max_parts: int, category: str = "unknown") -> Assembly:
    """One shape of the Manual-PA release layout as an :class:`Assembly`."""
    meta = read_json(shape_dir / "meta.json")
    if not isinstance(meta, dict) or not meta:
        raise UserError("meta.json must map part ids to part records", shape_dir / "meta.json")
    part_ids = sorted(meta, key=lambda s: (len(s), s))
    order_ids = read_json(shape_dir / "order.json")
    if sorted(map(str, order_ids)) != sorted(part_ids):
        raise UserError("order.json does not list exactly the parts of meta.json", shape_dir / "order.json")
    have_matrix = all("part_to_shape_matrix" in meta[p] for p in part_ids)
    if not have_matrix:
        poses = read_json(shape_dir / "poses.json")
        try:
            view0 = poses["0"]
            last = view0[max(view0, key=int)]
            part_pose = {p: np.asarray(last[p], dtype=np.float64) for p in part_ids}
        except (KeyError, TypeError, ValueError) as err:
            raise UserError(
                f"no view-0 pose of every part in the last step ({err})", shape_dir / "poses.json"
            ) from None
    meshes, points = [], []
    for p in part_ids:
        v, f = read_part_obj(shape_dir / "objs_normalized" / f"{p}.obj")
        pts = read_ply_points(shape_dir / "point_clouds_normalized" / f"{p}.ply")
        m = (
            np.asarray(meta[p]["part_to_shape_matrix"], dtype=np.float64)
            if have_matrix
            else P.pose_to_matrix(part_pose[p])
        )
        if m.shape != (4, 4) or not np.all(np.isfinite(m)):
            raise UserError(f"part {p}: pose is not a finite 4x4 transform", shape_dir)
        rot = Y_UP_TO_Z_UP @ m[:3, :3]
        t = Y_UP_TO_Z_UP @ m[:3, 3]
        meshes.append((v @ rot.T + t, f))
        points.append(pts @ rot.T + t)
    index = {p: k for k, p in enumerate(part_ids)}
    groups, seen = [], set()
    for p in part_ids:
        if p in seen:
            continue
        members = sorted(
            {index[str(q)] for q in meta[p].get("similar_parts", [p]) if str(q) in index} | {index[p]}
        )
        seen.update(part_ids[k] for k in members)
        groups.append(members)
    groups.sort(key=lambda g: g[0])
    return build_checked(
        shape_dir.name,
        str(meta[part_ids[0]].get("category", category)),
        meshes,
        shape_dir,
        max_parts,
        points=points,
        groups=groups,
        order=[index[str(p)] for p in order_ids],
        labels=[str(meta[p].get("label", "")) for p in part_ids],
        metadata={"source": "manual-pa", "part_ids": part_ids},
    )


def load_ikea_entry(root: Path, entry: dict, max_parts: int) -> Assembly:
    """One object of the IKEA-Manual layout as an :class:`Assembly`."""
    try:
        category, name = str(entry["category"]), str(entry["name"])
    except (KeyError, TypeError):
        raise UserError("an entry lacks 'category' or 'name'", root / "main_data.json") from None
    folder = root / "parts" / category / name
    objs = sorted(folder.glob("*.obj"))
    if not objs:
        raise UserError("no part OBJs", folder)
    meshes = []
    for obj in objs:
        v, f = read_part_obj(obj)
        meshes.append((v @ Y_UP_TO_Z_UP.T, f))
    groups = None
    relation = entry.get("geometric_equivalence_relation")
    if relation:
        n = len(objs)
        grouped = [sorted({int(i) for i in g}) for g in relation]
        covered = {i for g in grouped for i in g}
        if any(i >= n or i < 0 for i in covered):
            raise UserError(
                f"{category}/{name}: equivalence relation names a part beyond {n}", root / "main_data.json"
            )
        groups = sorted(grouped + [[i] for i in range(n) if i not in covered], key=lambda g: g[0])
    keep = ("connection_relation", "geometric_equivalence_relation", "assembly_tree", "parts_ct")
    metadata = {"source": "ikea-manual", "name": name, **{k: entry[k] for k in keep if k in entry}}
    metadata["steps"] = [
        {"parts": s.get("parts"), "connections": s.get("connections")} for s in entry.get("steps", [])
    ]
    return build_checked(
        derived_id(category, name),
        category.lower(),
        meshes,
        folder,
        max_parts,
        groups=groups,
        metadata=metadata,
    )


def _n_objs(folder: Path) -> dict:
    """``{"n_parts": k}`` counted from a folder's OBJ files (no file is read), or ``{}`` if none."""
    k = sum(1 for _ in folder.glob("*.obj"))
    return {"n_parts": k} if k else {}


def _name_part(value: object, k: int, what: str, main: Path) -> str:
    """An IKEA-Manual ``category`` / ``name``: one plain folder name under ``parts/``."""
    text = str(value)
    if not text or text in (".", "..") or "/" in text or "\\" in text or "\0" in text:
        raise UserError(f"entry {k}: {what} {text!r} is not a folder name", main)
    return text


def _ikea_entries(root: Path, main: Path) -> tuple[list, list[dict]]:
    items = read_json(main)
    if not isinstance(items, list):
        raise UserError("expected a list of objects", main)
    entries, seen = [], {}
    for k, item in enumerate(items):
        if not isinstance(item, dict) or "category" not in item or "name" not in item:
            raise UserError(f"entry {k} lacks 'category' or 'name'", main)
        category = _name_part(item["category"], k, "category", main)
        name = _name_part(item["name"], k, "name", main)
        asm_id = check_id(derived_id(category, name), main, f"entry {k}: assembly id")
        if asm_id in seen:
            raise UserError(f"entries {seen[asm_id]} and {k} both give assembly id {asm_id!r}", main)
        seen[asm_id] = k
        entries.append(
            {"id": asm_id, "category": category.lower(), "k": k, **_n_objs(root / "parts" / category / name)}
        )
    return items, entries


def detect(root: Path, max_parts: int) -> Dataset | None:
    """A read-only Dataset over ``root`` if it is in a public layout (Manual-PA, IKEA-Manual), else None.

    Only folder listings are read here: each assembly's files are read when it is asked for.
    """
    data = root / "data"
    if data.is_dir() and any(data.glob("*/meta.json")):
        shapes = sorted(p.parent for p in data.glob("*/meta.json"))
        entries = [
            {"id": check_id(s.name, s), "path": str(s.relative_to(root)), **_n_objs(s / "objs_normalized")}
            for s in shapes
        ]
        return Dataset(root, entries, lambda e: load_manualpa_shape(root / e["path"], max_parts), "manual-pa")
    main = root / "main_data.json"
    if main.exists():
        items, entries = _ikea_entries(root, main)
        return Dataset(
            root, entries, lambda e: load_ikea_entry(root, items[e["k"]], max_parts), "ikea-manual"
        )
    return None
