"""The furniture prior of refinement: parts stand square to the assembly's axes.

A part's canonical frame has the axes of its points' PCA (DESIGN "Conventions"), for a board, a
leg or a frame the axes of its box, and furniture is built square: on the held-out procedural
test split 83% of the parts' ground-truth rotations are a signed permutation of the axes (one of
the 24 rotations of a cube, within 1 degree), 58% on the 26 real products. A predicted rotation
a few degrees off such a rotation is most likely that rotation with an error (a side frame
tilted 4 degrees stands on one leg), so refinement tries it too.
"""

from __future__ import annotations

import numpy as np

from assembly_sim import pose as P
from assembly_sim.pose import CUBE_ROTATIONS


def square_rotations(quats: np.ndarray, max_deg: float, reach: np.ndarray | None = None,
                     max_move: float = np.inf) -> tuple[np.ndarray, np.ndarray]:
    """Each rotation within ``max_deg`` of a cube rotation replaced by it, when the turn moves
    the part's farthest point no more than ``max_move``.

    A big panel's prediction 10 degrees off square is as likely a part turned the wrong way
    (a near-symmetric board a quarter turn out) as a tilt; squaring it would move its edges
    far.

    Args:
        quats: ``(N, 4)`` unit quaternions (wxyz).
        max_deg: the largest turn that squares a rotation (0: none is squared).
        reach: ``(N,)`` each part's farthest surface point from its centre (default: none
            limits the turn).
        max_move: the farthest a squaring turn may move that point.
    Returns:
        ``(N, 4)`` the quaternions, squared where near enough, and ``(N,)`` bool, which were.
    """
    quats = np.asarray(quats, dtype=np.float64)
    rots = P.quat_to_matrix(quats)  # (N, 3, 3)
    # trace(C^T R) = 1 + 2 cos(angle between C and R)
    cos = (np.einsum("kij,nij->nk", CUBE_ROTATIONS, rots) - 1.0) / 2.0  # (N, 24)
    nearest = np.argmax(cos, axis=1)
    best = np.clip(cos[np.arange(len(quats)), nearest], -1.0, 1.0)
    squared = best >= np.cos(np.radians(max_deg))
    if reach is not None:
        squared &= 2.0 * np.sin(np.arccos(best) / 2.0) * np.asarray(reach) <= max_move
    out = quats.copy()
    if squared.any():
        out[squared] = P.matrix_to_quat(CUBE_ROTATIONS[nearest[squared]])
        # the same hemisphere as the prediction, so a pose file reads as a small change
        flip = np.sum(out * quats, axis=1) < 0
        out[flip] *= -1.0
    return out, squared
