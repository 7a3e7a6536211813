"""A vectorised numpy z-buffer triangle rasteriser.

Triangles are rasterised scanline by scanline, all triangles of a mesh at once: every (triangle,
row) pair gets the exact span of pixel centres the triangle covers on that row, every span is
expanded into pixels, and the nearest fragment per pixel wins. There is no Python loop over
triangles or pixels, and no pixel outside a triangle is ever visited (a bounding-box rasteriser
wastes most of its work on long diagonal triangles such as the sides of a tilted leg).

Pixel ``(row i, column j)`` has its centre at ``(u, v) = (j + 0.5, i + 0.5)`` in the camera's pixel
coordinates (see :mod:`assembly_sim.camera`). A pixel is covered when its centre is inside the
triangle or on its border (shared edges are covered by both triangles, so there are no cracks).
Depth is the camera-frame ``z``; ``1/z`` is interpolated linearly in screen space, which is exact
for a pinhole projection.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

NEAR = 1e-4
_EPS = 1e-7


@dataclass
class Raster:
    """The visible surface of one mesh in a crop of the image.

    Attributes:
        origin: ``(row, column)`` of the crop's top-left pixel in the full image.
        depth: ``(h, w)`` float32 camera-frame depth of the nearest surface, ``inf`` where empty.
        face: ``(h, w)`` int32 index of the visible face, ``-1`` where empty.
    """

    origin: tuple[int, int]
    depth: np.ndarray
    face: np.ndarray

    @property
    def covered(self) -> np.ndarray:
        """``(h, w)`` bool: pixels the mesh covers."""
        return self.face >= 0

    @property
    def shape(self) -> tuple[int, int]:
        """Crop size ``(h, w)``."""
        return self.depth.shape  # type: ignore[return-value]


def empty_raster() -> Raster:
    """A raster that covers no pixel (a mesh entirely outside the image)."""
    return Raster((0, 0), np.full((0, 0), np.inf, np.float32), np.full((0, 0), -1, np.int32))


def rasterize(
    vertices_cam: np.ndarray, faces: np.ndarray, intrinsic: np.ndarray, height: int, width: int
) -> Raster:
    """Rasterise a mesh given in camera coordinates (OpenCV axes: x right, y down, z forward).

    Triangles with a vertex closer than :data:`NEAR` (or behind the camera) are dropped; the
    manual cameras frame the whole shape, so that only happens for ill-posed custom cameras.

    Args:
        vertices_cam: ``(V, 3)`` vertices in the camera frame.
        faces: ``(F, 3)`` triangle vertex indices.
        intrinsic: ``(3, 3)`` pinhole matrix K.
        height, width: image size in pixels.
    Returns:
        The :class:`Raster` of the visible surface, cropped to the covered pixels' bounding box.
    """
    if height <= 0 or width <= 0:
        raise ValueError(f"image size must be positive, got {width}x{height}")
    v = np.asarray(vertices_cam, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    z = v[:, 2]
    safe_z = np.where(z > NEAR, z, 1.0)
    sx = intrinsic[0, 0] * v[:, 0] / safe_z + intrinsic[0, 2]
    sy = intrinsic[1, 1] * v[:, 1] / safe_z + intrinsic[1, 2]
    keep = np.all(z[faces] > NEAR, axis=1)
    x = sx[faces]  # (F, 3)
    y = sy[faces]
    w = 1.0 / safe_z[faces]
    area2 = (x[:, 1] - x[:, 0]) * (y[:, 2] - y[:, 0]) - (x[:, 2] - x[:, 0]) * (y[:, 1] - y[:, 0])
    keep &= np.abs(area2) > 1e-12
    row0 = np.maximum(np.ceil(y.min(axis=1) - 0.5 - _EPS), 0).astype(np.int64)
    row1 = np.minimum(np.floor(y.max(axis=1) - 0.5 + _EPS), height - 1).astype(np.int64)
    col_lo = np.ceil(x.min(axis=1) - 0.5 - _EPS)
    col_hi = np.floor(x.max(axis=1) - 0.5 + _EPS)
    keep &= (row1 >= row0) & (col_hi >= 0) & (col_lo <= width - 1)
    tri = np.flatnonzero(keep)
    if tri.size == 0:
        return empty_raster()
    x, y, w, area2, row0, row1 = x[tri], y[tri], w[tri], area2[tri], row0[tri], row1[tri]

    # 1/z as a plane over the screen: w(u, v) = a u + b v + c.
    dx1, dx2 = x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]
    dy1, dy2 = y[:, 1] - y[:, 0], y[:, 2] - y[:, 0]
    dw1, dw2 = w[:, 1] - w[:, 0], w[:, 2] - w[:, 0]
    a = (dw1 * dy2 - dw2 * dy1) / area2
    b = (dw2 * dx1 - dw1 * dx2) / area2
    c = w[:, 0] - a * x[:, 0] - b * y[:, 0]

    # One entry per (triangle, row).
    n_rows = row1 - row0 + 1
    t_row = np.repeat(np.arange(len(tri)), n_rows)
    start = np.cumsum(n_rows) - n_rows
    rows = row0[t_row] + (np.arange(t_row.size) - start[t_row])
    yc = rows + 0.5
    xt, yt = x[t_row], y[t_row]
    lo = np.full(t_row.size, np.inf)
    hi = np.full(t_row.size, -np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        for ea, eb in ((0, 1), (1, 2), (2, 0)):
            ya, yb, xa, xb = yt[:, ea], yt[:, eb], xt[:, ea], xt[:, eb]
            s = (yc - ya) / (yb - ya)
            # Horizontal edges give s = nan/inf and are skipped: their end points lie on the other two.
            ok = (s >= -_EPS) & (s <= 1.0 + _EPS)
            xe = xa + np.clip(s, 0.0, 1.0) * (xb - xa)
            lo = np.where(ok, np.minimum(lo, xe), lo)
            hi = np.where(ok, np.maximum(hi, xe), hi)
    c0 = np.maximum(np.ceil(lo - 0.5 - _EPS), 0)
    c1 = np.minimum(np.floor(hi - 0.5 + _EPS), width - 1)
    valid = np.isfinite(lo) & (c1 >= c0)
    if not valid.any():
        return empty_raster()
    t_row, rows, c0, c1 = t_row[valid], rows[valid], c0[valid].astype(np.int64), c1[valid].astype(np.int64)

    # One entry per covered pixel.
    n_cols = c1 - c0 + 1
    span = np.repeat(np.arange(t_row.size), n_cols)
    start = np.cumsum(n_cols) - n_cols
    cols = c0[span] + (np.arange(span.size) - start[span])
    prow = rows[span]
    t_pix = t_row[span]
    inv_z = a[t_pix] * (cols + 0.5) + b[t_pix] * (prow + 0.5) + c[t_pix]
    depth = (1.0 / np.maximum(inv_z, 1e-12)).astype(np.float32)

    r_min, r_max = int(prow.min()), int(prow.max())
    k_min, k_max = int(cols.min()), int(cols.max())
    h, wd = r_max - r_min + 1, k_max - k_min + 1
    pix = (prow - r_min) * wd + (cols - k_min)
    zbuf = np.full(h * wd, np.inf, dtype=np.float32)
    np.minimum.at(zbuf, pix, depth)
    win = depth == zbuf[pix]
    # Exact depth ties (shared edges) keep the lowest face index, whatever the fragment order.
    face = np.full(h * wd, np.iinfo(np.int32).max, dtype=np.int32)
    np.minimum.at(face, pix[win], tri[t_pix[win]].astype(np.int32))
    face[face == np.iinfo(np.int32).max] = -1
    return Raster((r_min, k_min), zbuf.reshape(h, wd), face.reshape(h, wd))
