"""Figures of the plausibility report, as PNG bytes (matplotlib, no pyplot global state).

- :func:`part_cd_histogram`, :func:`displacement_histogram`, :func:`penetration_histogram`,
  :func:`pa_vs_parts`: dataset-level plots from evaluation records.
- :func:`assembly_picture`: ground truth, prediction before settling and after settling side by
  side, offending parts (interpenetrating or displaced) tinted red. It draws with the manual
  renderer (:mod:`assembly_sim.manual.render`); :func:`mpl_assembly_view` is a matplotlib
  ``Poly3DCollection`` fallback for when that renderer cannot draw the scene.
"""

from __future__ import annotations

import io
from collections.abc import Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from PIL import Image, ImageDraw, ImageFont

from assembly_sim.assembly import Assembly
from assembly_sim.metrics.assembly_metrics import PA_THRESHOLD
from assembly_sim.physics.config import PhysicsConfig

RED = (220, 30, 30)
PRED_COLOR = "#c0392b"
GT_COLOR = "#2c7fb8"
# The default judge's thresholds, drawn as reference lines (the one home is PhysicsConfig).
PENETRATION_THRESHOLD = PhysicsConfig().depth_threshold
DISPLACEMENT_THRESHOLD = PhysicsConfig().displacement_threshold


def _png(fig: Figure) -> bytes:
    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    return buf.getvalue()


def _figure(width: float = 6.0, height: float = 3.6) -> Figure:
    fig = Figure(figsize=(width, height), layout="constrained")
    return fig


def _physics_values(records: list[dict], key: str) -> tuple[np.ndarray, np.ndarray]:
    out = []
    for which in ("prediction", "ground_truth"):
        vals = [r["physics"][which].get(key) for r in records if r.get("physics")]
        out.append(np.array([v for v in vals if v is not None], dtype=np.float64))
    return out[0], out[1]


def _log_bins(values: list[np.ndarray], floor: float) -> np.ndarray:
    allv = np.concatenate([v for v in values if len(v)] or [np.array([floor])])
    hi = max(float(np.max(allv)), floor * 10)
    return np.logspace(np.log10(floor), np.log10(hi) + 1e-9, 31)


def part_cd_histogram(records: list[dict], threshold: float = PA_THRESHOLD, mode: str = "manual_pa") -> bytes:
    """Histogram of every part's distance to its ground truth (log scale), PA threshold marked."""
    cds = np.array([d for r in records for d in r["geometry"]["part_cd"]], dtype=np.float64)
    floor = 1e-7
    fig = _figure()
    ax = fig.add_subplot()
    ax.hist(np.maximum(cds, floor), bins=_log_bins([cds], floor), color=PRED_COLOR, alpha=0.8)
    ax.axvline(threshold, color="k", ls="--", lw=1, label=f"PA threshold {threshold:g}")
    ax.set_xscale("log")
    label = "squared CD" if mode == "manual_pa" else "Image-PA CD (unsquared, averaged)"
    ax.set_xlabel(f"part distance ({label}; values below {floor:g} shown at {floor:g})")
    ax.set_ylabel("parts")
    ax.set_title(f"Part chamfer distance ({len(cds)} parts)")
    ax.legend()
    return _png(fig)


def _pred_gt_hist(
    records: list[dict], key: str, floor: float, threshold: float, xlabel: str, title: str
) -> bytes:
    pred, gt = _physics_values(records, key)
    fig = _figure()
    ax = fig.add_subplot()
    bins = _log_bins([pred, gt], floor)
    ax.hist(np.maximum(gt, floor), bins=bins, color=GT_COLOR, alpha=0.6, label=f"ground truth ({len(gt)})")
    ax.hist(
        np.maximum(pred, floor), bins=bins, color=PRED_COLOR, alpha=0.6, label=f"prediction ({len(pred)})"
    )
    ax.axvline(threshold, color="k", ls="--", lw=1, label=f"threshold {threshold:g}")
    ax.set_xscale("log")
    ax.set_xlabel(f"{xlabel} (values below {floor:g} shown at {floor:g})")
    ax.set_ylabel("assemblies")
    ax.set_title(title)
    ax.legend()
    return _png(fig)


def displacement_histogram(records: list[dict]) -> bytes:
    """Histogram of each assembly's largest part displacement in free settling, prediction vs GT."""
    return _pred_gt_hist(
        records,
        "max_displacement",
        1e-5,
        DISPLACEMENT_THRESHOLD,
        "max part displacement in free settling",
        "Settling displacement",
    )


def penetration_histogram(records: list[dict]) -> bytes:
    """Histogram of each assembly's deepest part-pair penetration, prediction vs GT."""
    return _pred_gt_hist(
        records,
        "max_penetration_depth",
        1e-5,
        PENETRATION_THRESHOLD,
        "max penetration depth",
        "Interpenetration depth",
    )


def pa_vs_parts(records: list[dict]) -> bytes:
    """Mean PA and SR per part count (lines) over the number of assemblies (bars)."""
    counts = sorted({r["n_parts"] for r in records})
    pa = [np.mean([r["geometry"]["pa"] for r in records if r["n_parts"] == n]) for n in counts]
    sr = [np.mean([r["geometry"]["sr"] for r in records if r["n_parts"] == n]) for n in counts]
    num = [sum(r["n_parts"] == n for r in records) for n in counts]
    fig = _figure()
    ax = fig.add_subplot()
    bars = ax.twinx()
    bars.bar(counts, num, color="0.85", width=0.8, label="assemblies")
    bars.set_ylabel("assemblies")
    ax.set_zorder(bars.get_zorder() + 1)
    ax.patch.set_visible(False)
    ax.plot(counts, pa, "o-", color=PRED_COLOR, label="PA")
    ax.plot(counts, sr, "s--", color=GT_COLOR, label="SR")
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("number of parts")
    ax.set_ylabel("mean over assemblies")
    ax.set_title("Part accuracy vs number of parts")
    if counts:
        ax.set_xticks(counts)
    ax.legend(loc="lower left")
    return _png(fig)


# ---------------------------------------------------------------- assembly pictures


def _finite(poses: np.ndarray | None) -> bool:
    return poses is not None and bool(np.all(np.isfinite(poses)))


def manual_view(
    assembly: Assembly, poses: np.ndarray, offending: Sequence[int], camera: object, size: int
) -> np.ndarray:
    """``(H, W, 3)`` uint8 line drawing of ``assembly`` posed by ``poses``, ``offending`` parts red."""
    from assembly_sim.manual.render import highlight, render_assembly

    image, ids = render_assembly(assembly, poses, camera=camera, size=size)
    return highlight(image, ids, {int(i): RED for i in offending}, alpha=0.6)


def mpl_assembly_view(
    assembly: Assembly,
    poses: np.ndarray,
    offending: Sequence[int],
    bounds: tuple[np.ndarray, np.ndarray],
    size: int,
) -> np.ndarray:
    """``(H, W, 3)`` uint8 shaded matplotlib 3D view (Poly3DCollection), ``offending`` parts red."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    fig = Figure(figsize=(size / 100, size / 100), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0, 0, 1, 1), projection="3d")
    bad = {int(i) for i in offending}
    light = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    for i, part in enumerate(assembly.parts):
        tri = assembly.world_vertices(i, poses)[part.faces]
        normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
        shade = 0.45 + 0.55 * np.abs(normal @ light)
        base = np.array([0.86, 0.12, 0.12]) if i in bad else np.array([0.75, 0.75, 0.72])
        colors = np.clip(shade[:, None] * base[None, :], 0, 1)
        ax.add_collection3d(
            Poly3DCollection(tri, facecolors=colors, edgecolors=(0, 0, 0, 0.25), linewidths=0.2)
        )
    lo, hi = bounds
    centre, half = 0.5 * (lo + hi), 0.5 * float(np.max(hi - lo)) + 1e-6
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(max(0.0, centre[2] - half), max(0.0, centre[2] - half) + 2 * half)
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=30, azim=-60)
    ax.set_axis_off()
    fig.canvas.draw()
    rgba = np.asarray(fig.canvas.buffer_rgba())
    return np.ascontiguousarray(rgba[..., :3])


def _bounds(assembly: Assembly, pose_sets: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    pts = np.concatenate([assembly.world_mesh(p)[0] for p in pose_sets])
    return pts.min(axis=0), pts.max(axis=0)


def labelled(panel: np.ndarray, text: str) -> np.ndarray:
    """``panel`` ``(H, W, 3)`` uint8 with ``text`` on a light band across its top."""
    img = Image.fromarray(panel)
    draw = ImageDraw.Draw(img)
    try:
        font = ImageFont.load_default(size=14)
    except TypeError:  # Pillow < 10.1 has no sized default font
        font = ImageFont.load_default()
    draw.rectangle((0, 0, img.width, 20), fill=(245, 245, 245))
    draw.text((6, 3), text, fill=(20, 20, 20), font=font)
    return np.asarray(img)


def _placeholder(size: int, text: str) -> np.ndarray:
    panel = np.full((size, size, 3), 235, dtype=np.uint8)
    img = Image.fromarray(panel)
    ImageDraw.Draw(img).text((10, size // 2), text, fill=(150, 20, 20))
    return np.asarray(img)


def assembly_picture(
    assembly: Assembly,
    before: np.ndarray,
    after: np.ndarray | None,
    offending: Sequence[int],
    size: int = 300,
    renderer: str = "auto",
    after_title: str = "after free settling",
) -> bytes:
    """PNG of three panels: ground truth, prediction ``before`` settling, and ``after`` settling.

    Args:
        assembly: the ground truth (its poses give the first panel).
        before: ``(N, 7)`` predicted poses as placed (lowered onto the ground).
        after: ``(N, 7)`` poses after free settling, or None (no physics: two panels).
        offending: parts tinted red in the prediction panels.
        size: panel side in pixels.
        renderer: ``"manual"`` (line drawing), ``"mpl"`` (shaded matplotlib) or ``"auto"`` (the
            line drawing, falling back to matplotlib if it fails).
        after_title: caption of the settled panel.
    """
    panels_spec: list[tuple[str, np.ndarray | None, Sequence[int]]] = [
        ("ground truth", assembly.poses, []),
        ("prediction" if after is None else "prediction, before settling", before, offending),
    ]
    if after is not None:
        panels_spec.append((after_title, after, offending))
    return panels_picture(assembly, panels_spec, 2, size, renderer)


def refined_picture(
    assembly: Assembly,
    before: np.ndarray,
    offending: Sequence[int],
    refined: np.ndarray,
    refined_after: np.ndarray | None,
    refined_offending: Sequence[int],
    size: int = 300,
    renderer: str = "auto",
    after_title: str = "refined, after free settling",
) -> bytes:
    """PNG of four panels: ground truth, prediction, refined prediction (``assembly-sim refine``)
    and the refined prediction after free settling (three without it); offending parts red."""
    panels_spec: list[tuple[str, np.ndarray | None, Sequence[int]]] = [
        ("ground truth", assembly.poses, []),
        ("prediction", before, offending),
        ("refined", refined, refined_offending),
    ]
    if refined_after is not None:
        panels_spec.append((after_title, refined_after, refined_offending))
    return panels_picture(assembly, panels_spec, 3, size, renderer)


def panels_picture(
    assembly: Assembly,
    panels_spec: list[tuple[str, np.ndarray | None, Sequence[int]]],
    shared: int,
    size: int = 300,
    renderer: str = "auto",
) -> bytes:
    """PNG of one row of labelled panels ``(title, poses, offending parts)``.

    The first ``shared`` panels share one camera, and the later ones too while they stay
    roughly in that frame; parts that fell far (or an exploded simulation) get their own.
    """
    ref = [p for _, p, _ in panels_spec[:shared] if _finite(p)]
    ref_lo, ref_hi = _bounds(assembly, ref)
    frames = [(ref_lo, ref_hi)] * len(panels_spec)
    for k, (_, poses, _) in enumerate(panels_spec[shared:], start=shared):
        if poses is not None and _finite(poses):
            a_lo, a_hi = _bounds(assembly, [poses])
            margin = 0.25 * float(np.max(ref_hi - ref_lo))
            if np.any(a_lo < ref_lo - margin) or np.any(a_hi > ref_hi + margin):
                frames[k] = (a_lo, a_hi)
    panels = []
    for (title, poses, bad), (lo, hi) in zip(panels_spec, frames, strict=True):
        if not _finite(poses):
            panels.append(labelled(_placeholder(size, "simulation exploded (non-finite poses)"), title))
            continue
        img = None
        if renderer in ("auto", "manual"):
            try:
                from assembly_sim.camera import view_camera

                cam = view_camera(0, lo, hi, width=size, height=size)
                img = manual_view(assembly, poses, bad, cam, size)
            except (ImportError, ValueError):
                if renderer == "manual":
                    raise
        if img is None:
            img = mpl_assembly_view(assembly, poses, bad, (lo, hi), size)
        panels.append(labelled(img, title))
    gap = np.full((size, 6, 3), 255, dtype=np.uint8)
    row = np.concatenate([x for p in panels for x in (p, gap)][:-1], axis=1)
    buf = io.BytesIO()
    Image.fromarray(row).save(buf, format="PNG", optimize=True)
    return buf.getvalue()
