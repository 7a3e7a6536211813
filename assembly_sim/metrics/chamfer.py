"""Chamfer distance between point clouds (numpy reference implementation).

Two conventions:

- ``"manual_pa"`` (the project's default, as the official Manual-PA code):
  ``CD(A, B) = mean_a min_b |a - b|^2 + mean_b min_a |a - b|^2`` (squared distances, the two
  directions summed).
- ``"image_pa"`` (Image-PA's own part-accuracy convention):
  ``CD(A, B) = (mean_a min_b |a - b| + mean_b min_a |a - b|) / 2`` (unsquared, averaged).

Nearest neighbours are exact. Tiny clouds are compared by batched brute force; anything larger
with a k-d tree per pair, which beats the full distance matrix already at 1000 x 1000 points
(about 1.3 ms against 30 ms: the brute-force matrix is memory-bound).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

MODES = ("manual_pa", "image_pa")

# Brute force materialises a (chunk, P, Q) float64 matrix; keep it around 16 MB.
_BRUTE_FORCE_ELEMENTS = 2_000_000
# Up to this many point pairs per comparison, batched brute force beats building k-d trees.
_BRUTE_FORCE_PAIRS = 4096


def nearest_sq_distances(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Squared distance from every point to its nearest neighbour in the other cloud.

    Args:
        a: ``(..., P, 3)`` points.
        b: ``(..., Q, 3)`` points; batch dimensions broadcast with ``a``'s.
    Returns:
        ``(d_ab (..., P), d_ba (..., Q))``: ``d_ab[..., p] = min_q |a_p - b_q|^2`` and the reverse.
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.ndim < 2 or b.ndim < 2 or a.shape[-1] != 3 or b.shape[-1] != 3:
        raise ValueError(f"point clouds must be (..., P, 3), got {a.shape} and {b.shape}")
    if a.shape[-2] == 0 or b.shape[-2] == 0:
        raise ValueError("point clouds must not be empty")
    batch = np.broadcast_shapes(a.shape[:-2], b.shape[:-2])
    a = np.broadcast_to(a, (*batch, *a.shape[-2:])).reshape(-1, *a.shape[-2:])
    b = np.broadcast_to(b, (*batch, *b.shape[-2:])).reshape(-1, *b.shape[-2:])
    n, p, q = a.shape[0], a.shape[1], b.shape[1]
    if p * q > _BRUTE_FORCE_PAIRS:
        d_ab = np.empty((n, p))
        d_ba = np.empty((n, q))
        for k in range(n):
            d_ab[k] = cKDTree(b[k]).query(a[k], k=1)[0] ** 2
            d_ba[k] = cKDTree(a[k]).query(b[k], k=1)[0] ** 2
    else:
        d_ab, d_ba = _brute_force(a, b)
    return d_ab.reshape(*batch, p), d_ba.reshape(*batch, q)


def _brute_force(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Batched exact nearest neighbours for ``a (n, P, 3)``, ``b (n, Q, 3)``."""
    n, p, q = a.shape[0], a.shape[1], b.shape[1]
    d_ab = np.empty((n, p))
    d_ba = np.empty((n, q))
    chunk = max(1, _BRUTE_FORCE_ELEMENTS // (p * q))
    for s in range(0, n, chunk):
        ca, cb = a[s : s + chunk], b[s : s + chunk]
        # |a|^2 + |b|^2 - 2 a.b finds the neighbour cheaply; it loses precision by cancellation,
        # so the distance to the neighbour it finds is then recomputed directly (exactly 0 for
        # coincident points).
        sq = (
            np.einsum("npi,npi->np", ca, ca)[:, :, None]
            + np.einsum("nqi,nqi->nq", cb, cb)[:, None, :]
            - 2.0 * np.matmul(ca, cb.transpose(0, 2, 1))
        )
        nn_ab = np.argmin(sq, axis=2)
        nn_ba = np.argmin(sq, axis=1)
        idx = np.arange(len(ca))[:, None]
        d_ab[s : s + chunk] = np.sum((ca - cb[idx, nn_ab]) ** 2, axis=-1)
        d_ba[s : s + chunk] = np.sum((cb - ca[idx, nn_ba]) ** 2, axis=-1)
    return d_ab, d_ba


def chamfer(a: np.ndarray, b: np.ndarray, mode: str = "manual_pa") -> np.ndarray:
    """Chamfer distance between point clouds, batched.

    Args:
        a: ``(..., P, 3)`` points.
        b: ``(..., Q, 3)`` points; batch dimensions broadcast with ``a``'s.
        mode: ``"manual_pa"`` (squared, summed) or ``"image_pa"`` (unsquared, averaged).
    Returns:
        ``(...)`` float64 distances (a 0-d array for unbatched input).
    """
    if mode not in MODES:
        raise ValueError(f"unknown chamfer mode {mode!r}; expected one of {MODES}")
    d_ab, d_ba = nearest_sq_distances(a, b)
    if mode == "manual_pa":
        return d_ab.mean(axis=-1) + d_ba.mean(axis=-1)
    return 0.5 * (np.sqrt(d_ab).mean(axis=-1) + np.sqrt(d_ba).mean(axis=-1))


def chamfer_matrix(a: np.ndarray, b: np.ndarray, mode: str = "manual_pa") -> np.ndarray:
    """Chamfer distance between every cloud of ``a`` and every cloud of ``b``.

    Args:
        a: ``(K, P, 3)`` point clouds.
        b: ``(L, Q, 3)`` point clouds.
        mode: as in :func:`chamfer`.
    Returns:
        ``(K, L)`` with entry ``[k, l] = chamfer(a[k], b[l])``. Builds one k-d tree per cloud
        instead of one per pair, and queries each tree with all the other side's points at once.
    """
    if mode not in MODES:
        raise ValueError(f"unknown chamfer mode {mode!r}; expected one of {MODES}")
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.ndim != 3 or b.ndim != 3 or a.shape[-1] != 3 or b.shape[-1] != 3:
        raise ValueError(f"expected (K, P, 3) and (L, Q, 3) clouds, got {a.shape} and {b.shape}")
    k, p = a.shape[:2]
    l, q = b.shape[:2]
    if p * q <= _BRUTE_FORCE_PAIRS:
        return chamfer(a[:, None], b[None, :], mode)
    # d_ab[k, l, :]: each point of a[k] to its nearest in b[l]; d_ba[k, l, :]: b[l] to a[k].
    d_ab = np.stack([cKDTree(b[j]).query(a.reshape(-1, 3), k=1)[0].reshape(k, p) for j in range(l)], axis=1)
    d_ba = np.stack([cKDTree(a[i]).query(b.reshape(-1, 3), k=1)[0].reshape(l, q) for i in range(k)], axis=0)
    if mode == "manual_pa":
        return (d_ab**2).mean(axis=-1) + (d_ba**2).mean(axis=-1)
    return 0.5 * (d_ab.mean(axis=-1) + d_ba.mean(axis=-1))
