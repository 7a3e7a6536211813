"""A vectorised numpy z-buffer triangle rasteriser.

Triangles are rasterised scanline by scanline, all triangles at once: every (triangle, line)
pair gets the exact span of pixel centres the triangle covers on that line, every span is expanded
into pixels, and the nearest fragment per pixel wins one min-scatter. Each triangle is scanned
across its shorter side (rows for wide triangles, columns for tall ones). There is no Python loop
over triangles or pixels, and no pixel outside a triangle is ever visited (a bounding-box
rasteriser wastes most of its work on long diagonal triangles such as the sides of a tilted leg).
:func:`rasterize_meshes` does this for several meshes in one pass (the parts of an assembly),
keeping a separate visible surface per mesh, so a manual step can later composite any subset.

Pixel ``(row i, column j)`` has its centre at ``(u, v) = (j + 0.5, i + 0.5)`` in the camera's pixel
coordinates (see :mod:`assembly_sim.camera`). A pixel is covered when its centre is inside the
triangle or on its border (shared edges are covered by both triangles, so there are no cracks).
Depth is the camera-frame ``z``; ``1/z`` is interpolated linearly in screen space, which is exact
for a pinhole projection.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

NEAR = 1e-4
_EPS = 1e-7


@dataclass
class Raster:
    """The visible surface of one mesh in a crop of the image (its triangles' pixel bounding box).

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


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of ``(M, 3)`` arrays (``np.cross`` costs several times more for small M)."""
    return np.stack(
        [
            a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1],
            a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
            a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0],
        ],
        axis=1,
    )


def closed_orientation(faces: np.ndarray) -> bool:
    """Whether a mesh ``(F, 3)`` is closed and consistently wound.

    That is: every directed edge occurs once and so does its reverse. The signed volume then says
    whether the winding is outward or inward.
    """
    faces = np.asarray(faces, dtype=np.int64)
    e = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    n = int(faces.max()) + 1
    fwd = np.sort(e[:, 0] * n + e[:, 1])
    if np.any(fwd[1:] == fwd[:-1]):
        return False
    return bool(np.array_equal(fwd, np.sort(e[:, 1] * n + e[:, 0])))


def front_faces(vertices_cam: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Indices of the faces to rasterise: back faces are culled when that cannot change the image.

    Culling is only safe for closed, consistently wound meshes (their back faces are always hidden
    behind front faces); any other mesh keeps every face. The camera is at the origin.
    """
    faces = np.asarray(faces, dtype=np.int64)
    if not closed_orientation(faces):
        return np.arange(len(faces))
    t = np.asarray(vertices_cam, dtype=np.float64)[faces]
    n = cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    facing = np.einsum("ij,ij->i", n, t.sum(axis=1))  # < 0: the normal points towards the camera
    # sum_f n_f . p_f = 18 * signed volume (p_f = sum of the face's three vertices).
    vol = facing.sum()
    if vol == 0.0:
        return np.arange(len(faces))
    return np.flatnonzero(facing * np.sign(vol) < 0)


def rasterize(
    vertices_cam: np.ndarray,
    faces: np.ndarray,
    intrinsic: np.ndarray,
    height: int,
    width: int,
    cull: bool = True,
) -> Raster:
    """Rasterise one mesh given in camera coordinates (see :func:`rasterize_meshes`)."""
    return rasterize_meshes([vertices_cam], [faces], intrinsic, height, width, cull)[0]


def rasterize_meshes(
    vertices_cam: Sequence[np.ndarray],
    faces: Sequence[np.ndarray],
    intrinsic: np.ndarray,
    height: int,
    width: int,
    cull: bool = True,
) -> list[Raster]:
    """Rasterise meshes given in camera coordinates (OpenCV axes: x right, y down, z forward).

    Each mesh gets its own visible surface (meshes do not occlude each other here), all in one
    vectorised pass. Triangles with a vertex closer than :data:`NEAR` (or behind the camera) are
    dropped; the manual cameras frame the whole shape, so that only happens for custom cameras.

    Args:
        vertices_cam: per mesh ``(V_m, 3)`` vertices in the camera frame.
        faces: per mesh ``(F_m, 3)`` triangle vertex indices.
        intrinsic: ``(3, 3)`` pinhole matrix K.
        height, width: image size in pixels.
        cull: skip back faces of closed, consistently wound meshes (same image, about half the work).
    Returns:
        Per mesh the :class:`Raster` of its visible surface, cropped to its triangles' pixel
        bounding box; face indices refer to that mesh's ``faces``.
    """
    if height <= 0 or width <= 0:
        raise ValueError(f"image size must be positive, got {width}x{height}")
    if len(vertices_cam) != len(faces):
        raise ValueError(f"{len(vertices_cam)} vertex arrays but {len(faces)} face arrays")
    n_mesh = len(faces)
    tris, owners, local = [], [], []
    for m, (v, f) in enumerate(zip(vertices_cam, faces, strict=True)):
        v = np.asarray(v, dtype=np.float64)
        f = np.asarray(f, dtype=np.int64)
        ids = front_faces(v, f) if cull else np.arange(len(f))
        tris.append(v[f[ids]])
        owners.append(np.full(len(ids), m, dtype=np.int64))
        local.append(ids)
    out = [empty_raster() for _ in range(n_mesh)]
    if n_mesh == 0:
        return out
    t3 = np.concatenate(tris)  # (T, 3 vertices, xyz)
    owner, face_id = np.concatenate(owners), np.concatenate(local)
    z = t3[:, :, 2]
    keep = np.all(z > NEAR, axis=1)
    z = np.where(keep[:, None], z, 1.0)
    x = intrinsic[0, 0] * t3[:, :, 0] / z + intrinsic[0, 2]  # (T, 3)
    y = intrinsic[1, 1] * t3[:, :, 1] / z + intrinsic[1, 2]
    w = 1.0 / z
    area2 = (x[:, 1] - x[:, 0]) * (y[:, 2] - y[:, 0]) - (x[:, 2] - x[:, 0]) * (y[:, 1] - y[:, 0])
    keep &= np.abs(area2) > 1e-12
    keep &= (y.max(axis=1) >= 0.5 - _EPS) & (y.min(axis=1) <= height - 0.5 + _EPS)
    keep &= (x.max(axis=1) >= 0.5 - _EPS) & (x.min(axis=1) <= width - 0.5 + _EPS)
    tri = np.flatnonzero(keep)
    if tri.size == 0:
        return out
    x, y, w, area2 = x[tri], y[tri], w[tri], area2[tri]

    # 1/z as a plane over the screen: w(u, v) = a u + b v + c.
    dx1, dx2 = x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]
    dy1, dy2 = y[:, 1] - y[:, 0], y[:, 2] - y[:, 0]
    dw1, dw2 = w[:, 1] - w[:, 0], w[:, 2] - w[:, 0]
    a = (dw1 * dy2 - dw2 * dy1) / area2
    b = (dw2 * dx1 - dw1 * dx2) / area2
    c = w[:, 0] - a * x[:, 0] - b * y[:, 0]

    # Scan each triangle across its shorter side (rows for wide ones, columns for tall ones), so a
    # thin post costs a few long spans instead of hundreds of one-pixel ones.
    tall = np.ptp(y, axis=1) > np.ptp(x, axis=1)
    wide_t, tall_t = np.flatnonzero(~tall), np.flatnonzero(tall)
    s_wide = _spans(x[wide_t], y[wide_t], height, width)
    s_tall = _spans(y[tall_t], x[tall_t], width, height)
    span_tri = np.concatenate([wide_t[s_wide[0]], tall_t[s_tall[0]]])
    if span_tri.size == 0:
        return out
    line = np.concatenate([s_wide[1], s_tall[1]])
    first = np.concatenate([s_wide[2], s_tall[2]])
    n_px = np.concatenate([s_wide[3] - s_wide[2] + 1, s_tall[3] - s_tall[2] + 1])
    by_col = np.concatenate([np.zeros(len(s_wide[0]), bool), np.ones(len(s_tall[0]), bool)])
    row = np.where(by_col, first, line)  # first pixel of each span
    col = np.where(by_col, line, first)

    # Each mesh's crop (its triangles' pixel bounding box) is a slice of one packed buffer, so the
    # z-test is one scatter for all meshes.
    r_min, k_min = np.full(n_mesh, height), np.full(n_mesh, width)
    r_max, k_max = np.full(n_mesh, -1), np.full(n_mesh, -1)
    m_tri = owner[tri]
    np.minimum.at(r_min, m_tri, np.clip(np.ceil(y.min(axis=1) - 0.5 - _EPS), 0, height - 1).astype(np.int64))
    np.minimum.at(k_min, m_tri, np.clip(np.ceil(x.min(axis=1) - 0.5 - _EPS), 0, width - 1).astype(np.int64))
    np.maximum.at(r_max, m_tri, np.clip(np.floor(y.max(axis=1) - 0.5 + _EPS), 0, height - 1).astype(np.int64))
    np.maximum.at(k_max, m_tri, np.clip(np.floor(x.max(axis=1) - 0.5 + _EPS), 0, width - 1).astype(np.int64))
    present = np.flatnonzero(r_max >= 0)
    hgt = np.where(r_max >= 0, r_max - r_min + 1, 0)
    wid = np.where(r_max >= 0, k_max - k_min + 1, 0)
    area = hgt * wid
    offset = np.cumsum(area) - area

    # Along a span the packed index and 1/z both step linearly: set them up per span, then
    # expand into one entry per covered pixel.
    m_span = owner[tri[span_tri]]
    pix0 = offset[m_span] + (row - r_min[m_span]) * wid[m_span] + (col - k_min[m_span])
    stride = np.where(by_col, wid[m_span], 1)
    inv0 = a[span_tri] * (col + 0.5) + b[span_tri] * (row + 0.5) + c[span_tri]
    dinv = np.where(by_col, b[span_tri], a[span_tri])
    span = np.repeat(np.arange(span_tri.size), n_px)
    step = np.arange(span.size) - (np.cumsum(n_px) - n_px)[span]
    pix = pix0[span] + stride[span] * step
    depth = (1.0 / np.maximum(inv0[span] + dinv[span] * step, 1e-12)).astype(np.float32)
    # Positive float32 bits order like the floats, so (depth bits, face) packed into one int64
    # makes the nearest fragment, and among exact ties the lowest face, win a single min-scatter.
    key = (depth.view(np.int32).astype(np.int64) << 32) | face_id[tri[span_tri]][span]
    # The empty key decodes to depth +inf and face -1 (all low bits set wrap to -1 as int32).
    empty = (int(np.float32(np.inf).view(np.int32)) << 32) | 0xFFFFFFFF
    buf = np.full(int(area.sum()), empty, dtype=np.int64)
    np.minimum.at(buf, pix, key)
    zbuf = (buf >> 32).astype(np.int32).view(np.float32)
    fbuf = (buf & 0xFFFFFFFF).astype(np.int32)
    for m in present:
        sl = slice(int(offset[m]), int(offset[m] + area[m]))
        shape = (int(hgt[m]), int(wid[m]))
        out[m] = Raster((int(r_min[m]), int(k_min[m])), zbuf[sl].reshape(shape), fbuf[sl].reshape(shape))
    return out


def _spans(x: np.ndarray, y: np.ndarray, n_lines: int, n_along: int) -> tuple[np.ndarray, ...]:
    """Pixel-centre spans covered by triangles, scanning lines of constant ``y``.

    Args:
        x, y: ``(T, 3)`` triangle vertex coordinates along and across the scan lines.
        n_lines: number of scan lines (pixels across); ``n_along``: pixels along a line.
    Returns:
        ``(tri, line, first, last)`` per non-empty span: the triangle index, the scan line and the
        first and last covered pixel on it (inclusive).
    """
    line0 = np.maximum(np.ceil(y.min(axis=1) - 0.5 - _EPS), 0).astype(np.int64)
    line1 = np.minimum(np.floor(y.max(axis=1) - 0.5 + _EPS), n_lines - 1).astype(np.int64)
    n = np.maximum(line1 - line0 + 1, 0)
    t = np.repeat(np.arange(len(x)), n)
    start = np.cumsum(n) - n
    lines = line0[t] + (np.arange(t.size) - start[t])
    yc = lines + 0.5
    xt, yt = x[t], y[t]
    lo = np.full(t.size, np.inf)
    hi = np.full(t.size, -np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        for ea, eb in ((0, 1), (1, 2), (2, 0)):
            ya, yb, xa, xb = yt[:, ea], yt[:, eb], xt[:, ea], xt[:, eb]
            s = (yc - ya) / (yb - ya)
            # Edges along the scan line give s = nan/inf and are skipped: their ends lie on the others.
            ok = (s >= -_EPS) & (s <= 1.0 + _EPS)
            xe = xa + np.clip(s, 0.0, 1.0) * (xb - xa)
            lo = np.where(ok, np.minimum(lo, xe), lo)
            hi = np.where(ok, np.maximum(hi, xe), hi)
    first = np.maximum(np.ceil(lo - 0.5 - _EPS), 0)
    last = np.minimum(np.floor(hi - 0.5 + _EPS), n_along - 1)
    valid = np.isfinite(lo) & (last >= first)
    return t[valid], lines[valid], first[valid].astype(np.int64), last[valid].astype(np.int64)
