"""Line drawings of arbitrary posed parts, for manuals, reports and environments.

- :func:`render_parts`: the drawing ``(H, W)`` uint8 (255 = paper, 0 = line) of posed meshes.
- :func:`render_parts_ids`: the same drawing and the per-pixel visible part index (-1 = paper).
- :func:`render_assembly`: an assembly (ground truth or predicted poses) from a manual view.
- :func:`frame_camera`: the camera of a manual view framing a set of posed meshes.
- :func:`highlight`: tint chosen parts of a drawing in colour (RGB), using the part-id map.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from assembly_sim.assembly import Assembly, validate_mesh
from assembly_sim.camera import Camera, view_camera
from assembly_sim.manual.lines import (
    DEFAULT_STYLE,
    Compositor,
    LineStyle,
    downsample_ids,
    downsample_lines,
    part_layers,
    supersampled,
)


def _check_meshes(vertices_list: Sequence[np.ndarray], faces_list: Sequence[np.ndarray]) -> None:
    if len(vertices_list) != len(faces_list):
        raise ValueError(f"{len(vertices_list)} vertex arrays but {len(faces_list)} face arrays")
    if len(vertices_list) > np.iinfo(np.int16).max:
        raise ValueError(f"too many parts ({len(vertices_list)})")
    for i, (v, f) in enumerate(zip(vertices_list, faces_list, strict=True)):
        validate_mesh(np.asarray(v, dtype=np.float64), np.asarray(f), f"part {i}")


def _check_camera(camera: Camera) -> None:
    if camera.width <= 0 or camera.height <= 0:
        raise ValueError(f"image size must be positive, got {camera.width}x{camera.height}")


def frame_camera(
    vertices_list: Sequence[np.ndarray], view: int = 0, size: int | tuple[int, int] = 224
) -> Camera:
    """The camera of manual view ``view`` (0..8) framing the union of posed vertex arrays ``(V_i, 3)``.

    ``size`` is an int (square) or ``(height, width)``.
    """
    height, width = image_size(size)
    pts = np.concatenate([np.asarray(v, dtype=np.float64).reshape(-1, 3) for v in vertices_list])
    if len(pts) == 0 or not np.all(np.isfinite(pts)):
        raise ValueError("cannot frame empty or non-finite vertices")
    return view_camera(view, pts.min(axis=0), pts.max(axis=0), width=width, height=height)


def image_size(size: int | tuple[int, int]) -> tuple[int, int]:
    """``(height, width)`` from an int (square) or a pair; ``ValueError`` unless both are positive."""
    if isinstance(size, (int, np.integer)):
        h = w = int(size)
    else:
        try:
            h, w = (int(s) for s in size)
        except (TypeError, ValueError):
            raise ValueError(f"image size must be an int or (height, width), got {size!r}") from None
    if h <= 0 or w <= 0:
        raise ValueError(f"image size must be positive, got {size!r}")
    return h, w


def render_parts_ids(
    vertices_list: Sequence[np.ndarray],
    faces_list: Sequence[np.ndarray],
    camera: Camera,
    style: LineStyle = DEFAULT_STYLE,
) -> tuple[np.ndarray, np.ndarray]:
    """Draw posed meshes as a line drawing and return which part each pixel shows.

    Args:
        vertices_list: per part ``(V_i, 3)`` world-frame vertices.
        faces_list: per part ``(F_i, 3)`` triangles.
        camera: output camera (its width and height set the image size).
    Returns:
        ``image`` ``(H, W)`` uint8 (255 = paper, 0 = line) and ``part_ids`` ``(H, W)`` int16
        (index into ``vertices_list`` of the visible part, -1 where the paper shows).
    """
    style.validate()
    _check_camera(camera)
    _check_meshes(vertices_list, faces_list)
    s = int(style.supersample)
    fine = supersampled(camera, s)
    comp = Compositor(fine.height, fine.width)
    for i, layer in enumerate(part_layers(vertices_list, faces_list, fine, style)):
        comp.add(layer, i)
    return downsample_lines(comp.line_mask(style), s), downsample_ids(comp.ids, s)


def render_parts(
    vertices_list: Sequence[np.ndarray],
    faces_list: Sequence[np.ndarray],
    camera: Camera,
    style: LineStyle = DEFAULT_STYLE,
) -> np.ndarray:
    """``(H, W)`` uint8 line drawing of posed meshes (see :func:`render_parts_ids`)."""
    return render_parts_ids(vertices_list, faces_list, camera, style)[0]


def render_assembly(
    assembly: Assembly,
    poses: np.ndarray | None = None,
    view: int = 0,
    size: int | tuple[int, int] = 224,
    parts: Sequence[int] | None = None,
    camera: Camera | None = None,
    style: LineStyle = DEFAULT_STYLE,
) -> tuple[np.ndarray, np.ndarray]:
    """Draw an assembly with ``poses`` ``(N, 7)`` (default: ground truth) from manual view ``view``.

    The camera frames the posed shape unless ``camera`` is given (pass the ground-truth manual's
    camera to compare a prediction with its manual). ``parts`` restricts the drawing to a subset.
    Returns ``(image (H, W) uint8, part_ids (H, W) int16)``; part ids are assembly part indices.
    """
    idx = list(range(assembly.n_parts)) if parts is None else [int(i) for i in parts]
    if not idx:
        raise ValueError("no parts to draw")
    verts = [assembly.world_vertices(i, poses) for i in idx]
    faces = [assembly.parts[i].faces for i in idx]
    cam = camera if camera is not None else frame_camera(verts, view, size)
    image, ids = render_parts_ids(verts, faces, cam, style)
    lut = np.asarray([-1, *idx], dtype=np.int16)
    return image, lut[ids.astype(np.int64) + 1]


def highlight(
    image: np.ndarray,
    part_ids: np.ndarray,
    colors: Mapping[int, tuple[int, int, int]],
    alpha: float = 0.45,
) -> np.ndarray:
    """Tint the pixels of chosen parts: ``(H, W)`` drawing + ``(H, W)`` ids -> ``(H, W, 3)`` uint8 RGB.

    ``colors`` maps a part id to an RGB colour; lines stay dark, the paper under a part is tinted.
    """
    rgb = np.repeat(np.asarray(image, dtype=np.float32)[..., None], 3, axis=-1)
    for pid, color in colors.items():
        sel = part_ids == pid
        if sel.any():
            tint = np.asarray(color, dtype=np.float32)
            # Multiply: white paper becomes the tint, black lines stay black.
            rgb[sel] = (1 - alpha) * rgb[sel] + alpha * rgb[sel] * tint / 255.0
    return np.clip(np.round(rgb), 0, 255).astype(np.uint8)
