"""Technical line drawings from z-buffers: silhouettes, part boundaries and crease edges.

Lines are found in image space on a supersampled grid, then box-filtered down, which gives
anti-aliased lines of a uniform width and removes hidden lines for free (only the visible surface
is ever looked at). Three kinds of line, as in a Freestyle manual:

- silhouettes and part boundaries: neighbouring pixels showing different parts (or a part and the
  paper) — computed on the composite of a step, so they follow occlusion between parts;
- creases: neighbouring pixels of one part whose faces meet at more than ``crease_deg`` degrees
  (normals are turned towards the camera first, so inconsistent winding does not matter);
- self-occlusion contours: neighbouring pixels of one part lying on surfaces more than
  ``gap_px`` pixel footprints apart (a concave part overlapping itself).

Creases and self-occlusion depend on one part alone, so they are found once per part and view
(:func:`part_layer`); a step is then a depth composite of its parts' layers
(:class:`Compositor`), which is what makes a whole manual cheap to draw.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from assembly_sim.camera import Camera
from assembly_sim.manual.raster import Raster, cross, rasterize_meshes


@dataclass(frozen=True)
class LineStyle:
    """How lines are drawn.

    Attributes:
        supersample: lines are found on a grid this many times finer, then averaged down.
        line_width: line width in output pixels.
        crease_deg: a crease is drawn where adjacent faces meet at more than this angle.
        gap_px: a part's surfaces farther apart than this many pixel footprints are separated by
            a contour line (self-occlusion).
    """

    supersample: int = 2
    line_width: float = 1.0
    crease_deg: float = 30.0
    gap_px: float = 4.0

    def validate(self) -> None:
        """Raise ``ValueError`` for a style that cannot be drawn."""
        if int(self.supersample) != self.supersample or self.supersample < 1:
            raise ValueError(f"supersample must be a positive integer, got {self.supersample}")
        if not self.line_width > 0:
            raise ValueError(f"line_width must be positive, got {self.line_width}")
        if not 0 < self.crease_deg < 180:
            raise ValueError(f"crease_deg must be in (0, 180), got {self.crease_deg}")
        if not self.gap_px > 0:
            raise ValueError(f"gap_px must be positive, got {self.gap_px}")


DEFAULT_STYLE = LineStyle()


@dataclass
class PartLayer:
    """One part rasterised in one (supersampled) view, with its own crease/contour pixels.

    Attributes:
        raster: the part's visible surface (crop, depth, face index).
        lines: ``(h, w)`` bool, crease and self-occlusion line pixels inside the crop.
    """

    raster: Raster
    lines: np.ndarray


def supersampled(camera: Camera, factor: int) -> Camera:
    """The same camera with ``factor`` times as many pixels per side (same field of view)."""
    return Camera(camera.eye, camera.target, camera.up, camera.fov_y_deg, camera.width * factor,
                  camera.height * factor)


def part_layer(
    vertices: np.ndarray, faces: np.ndarray, camera: Camera, style: LineStyle = DEFAULT_STYLE
) -> PartLayer:
    """One posed part's :class:`PartLayer` (see :func:`part_layers`)."""
    return part_layers([vertices], [faces], camera, style)[0]


def part_layers(
    vertices_list: Sequence[np.ndarray],
    faces_list: Sequence[np.ndarray],
    camera: Camera,
    style: LineStyle = DEFAULT_STYLE,
) -> list[PartLayer]:
    """Rasterise posed parts (each on its own) and find each one's creases and contours.

    Args:
        vertices_list: per part ``(V_i, 3)`` world-frame vertices.
        faces_list: per part ``(F_i, 3)`` triangles.
        camera: the camera at the resolution to draw at (already supersampled).
    """
    ext = camera.extrinsic
    k = camera.intrinsic
    cam_v = [np.asarray(v, dtype=np.float64) @ ext[:3, :3].T + ext[:3, 3] for v in vertices_list]
    faces_list = [np.asarray(f, dtype=np.int64) for f in faces_list]
    rasters = rasterize_meshes(cam_v, faces_list, k, camera.height, camera.width)
    cos_crease = np.cos(np.deg2rad(style.crease_deg))
    layers = []
    for v, f, ras in zip(cam_v, faces_list, rasters, strict=True):
        lines = np.zeros(ras.shape, dtype=bool)
        if lines.size:
            tri = v[f]
            n = cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
            n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
            # The visible side of a face faces the camera (at the origin of the camera frame).
            n[np.einsum("ij,ij->i", n, tri.sum(axis=1)) > 0] *= -1
            _mark_lines(lines, ras, n, k, cos_crease, style.gap_px)
        layers.append(PartLayer(ras, lines))
    return layers


def _mark_lines(
    lines: np.ndarray, ras: Raster, normals: np.ndarray, k: np.ndarray, cos_crease: float, gap_px: float
) -> None:
    """Set ``lines`` on both pixels of each neighbour pair split by a crease or a depth gap."""
    r0, c0 = ras.origin
    face, depth = ras.face, ras.depth
    for axis in (0, 1):
        a = (slice(None), slice(None, -1)) if axis == 1 else (slice(None, -1), slice(None))
        b = (slice(None), slice(1, None)) if axis == 1 else (slice(1, None), slice(None))
        fa, fb = face[a], face[b]
        # Only neighbours on different faces can be separated by a line (a face is flat).
        rows, cols = np.nonzero((fa >= 0) & (fb >= 0) & (fa != fb))
        if rows.size == 0:
            continue
        rows_b, cols_b = rows + (axis == 0), cols + (axis == 1)
        na, nb = normals[fa[rows, cols]], normals[fb[rows, cols]]
        crease = np.einsum("ij,ij->i", na, nb) < cos_crease
        pa = _points(depth[rows, cols], rows + r0, cols + c0, k)
        pb = _points(depth[rows_b, cols_b], rows_b + r0, cols_b + c0, k)
        d = pb - pa
        # Distance of each point from the other's face plane; a crease keeps one of them tiny.
        gap = np.minimum(np.abs(np.einsum("ij,ij->i", na, d)), np.abs(np.einsum("ij,ij->i", nb, d)))
        edge = crease | (gap > gap_px / k[0, 0] * np.minimum(pa[:, 2], pb[:, 2]))
        lines[rows[edge], cols[edge]] = True
        lines[rows_b[edge], cols_b[edge]] = True


def _points(depth: np.ndarray, rows: np.ndarray, cols: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Camera-frame points ``(M, 3)`` seen at pixel centres ``(rows, cols)`` with depths ``(M,)``."""
    z = depth.astype(np.float64)
    return np.stack([z * (cols + 0.5 - k[0, 2]) / k[0, 0], z * (rows + 0.5 - k[1, 2]) / k[1, 1], z], axis=1)


class Compositor:
    """Depth-composites part layers into one step and draws its lines.

    Parts can be added in any order; the nearest surface wins each pixel (exact ties keep the
    part added first). Buffers are at the supersampled resolution.
    """

    def __init__(self, height: int, width: int) -> None:
        self.depth = np.full((height, width), np.inf, dtype=np.float32)
        self.ids = np.full((height, width), -1, dtype=np.int16)
        self.inner = np.zeros((height, width), dtype=bool)

    def copy(self) -> Compositor:
        """An independent copy of the current buffers."""
        out = Compositor.__new__(Compositor)
        out.depth, out.ids, out.inner = self.depth.copy(), self.ids.copy(), self.inner.copy()
        return out

    def add(self, layer: PartLayer, part_id: int) -> None:
        """Composite ``layer`` as part ``part_id``."""
        h, w = layer.raster.shape
        if h == 0 or w == 0:
            return
        r0, c0 = layer.raster.origin
        region = (slice(r0, r0 + h), slice(c0, c0 + w))
        closer = layer.raster.depth < self.depth[region]
        self.depth[region][closer] = layer.raster.depth[closer]
        self.ids[region][closer] = part_id
        self.inner[region][closer] = layer.lines[closer]

    def line_mask(self, style: LineStyle = DEFAULT_STYLE) -> np.ndarray:
        """``(H, W)`` bool line pixels at the supersampled resolution."""
        ids = self.ids
        out = self.inner.copy()
        dx = ids[:, 1:] != ids[:, :-1]
        out[:, 1:] |= dx
        out[:, :-1] |= dx
        dy = ids[1:, :] != ids[:-1, :]
        out[1:, :] |= dy
        out[:-1, :] |= dy
        # Boundaries marked on both sides are two fine pixels wide; widen to the requested width.
        return dilate(out, int(round((style.line_width * style.supersample - 2.0) / 2.0)))


def dilate(mask: np.ndarray, radius: int) -> np.ndarray:
    """Dilate a bool image ``(H, W)`` by ``radius`` pixels with a square structuring element."""
    out = mask
    for _ in range(max(0, radius)):
        grown = out.copy()
        grown[1:] |= out[:-1]
        grown[:-1] |= out[1:]
        g2 = grown.copy()
        g2[:, 1:] |= grown[:, :-1]
        g2[:, :-1] |= grown[:, 1:]
        out = g2
    return out


def _block_sum(mask: np.ndarray, factor: int) -> np.ndarray:
    """``(H, W)`` count of set pixels in each ``factor x factor`` block of ``mask`` ``(H*f, W*f)``."""
    m = mask.view(np.uint8) if mask.dtype == bool else mask.astype(np.uint8)
    # Strided slice sums: far faster than reshape(...).sum(axis=(1, 3)) on these small blocks.
    rows = m[0::factor].astype(np.uint16)
    for a in range(1, factor):
        rows += m[a::factor]
    out = rows[:, 0::factor].copy()
    for b in range(1, factor):
        out += rows[:, b::factor]
    return out


def downsample_lines(lines: np.ndarray, factor: int) -> np.ndarray:
    """Box-filter a fine line mask ``(H*f, W*f)`` into a ``(H, W)`` uint8 drawing (255 = paper)."""
    if factor == 1:
        return np.where(lines, 0, 255).astype(np.uint8)
    n = factor * factor
    cover = _block_sum(lines, factor).astype(np.int32)
    return (255 - (255 * cover + n // 2) // n).astype(np.uint8)


def downsample_any(mask: np.ndarray, factor: int) -> np.ndarray:
    """``(H, W)`` bool: output pixels where any fine pixel of ``mask`` ``(H*f, W*f)`` is set."""
    return _block_sum(mask, factor) > 0


def downsample_ids(ids: np.ndarray, factor: int) -> np.ndarray:
    """``(H, W)`` part ids sampled at the fine pixel nearest each output pixel's centre."""
    return ids[factor // 2 :: factor, factor // 2 :: factor].copy()
