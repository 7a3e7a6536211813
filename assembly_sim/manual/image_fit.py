"""Predicted poses fitted to the manual's step drawings: square turns and image-plane slides.

A pose network places a part about where its step diagram shows it, but not exactly: on the 26
real products, with the ground-truth order, 85 of 260 parts miss PA's threshold; their
translation error is 0.03-0.04 in the image plane and 0.11 in depth (medians, in the manual
camera's frame), and some are turned a quarter or half turn about an axis. The drawing pins down
both the image plane and such turns. So each step of the prediction is drawn as the manual draws
it (:func:`~assembly_sim.manual.manual.render_manual`: parts composited in the predicted order,
step by step, from the step's camera), and the lines that step adds (its *new ink*: line pixels
that were paper the step before) are compared with the manual's own new ink of that step. The
cost of a match is the sum of two mean truncated distances, from each drawing's line pixels to
the other's, at the best image shift (:func:`best_shift`).

- A part that matches poorly is tried in the other 23 square turns of its axes (a signed
  permutation, about its canonical origin), and turned when one matches clearly better; then
  tilted a few degrees either way about each of the furniture's axes (about its centre), and
  tilted when that matches clearly better. The network tilts parts by 5-20 degrees: on the 500
  held-out procedural assemblies, after the square turns, 22% of parts have a point 0.02 off by
  their rotation alone (18% after the tilts), and the refinement turns a part 6 degrees at most.
- The best shift then moves the part at its own depth, when it matches well and clearly better
  than no shift: a part assigned to the wrong step, or one whose lines the manual hides,
  matches no shift well and stays.

Depth is left alone: fitting the drawing's scale too made the real products worse (PA 0.69 ->
0.60 with the ground-truth order). Steps that add more than one part are left as they are
(their new ink mixes the parts). In a multi-view manual, a step whose view differs from the step
before has its whole image as new ink (the manual's own diff), so the fit there is weaker.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import distance_transform_edt

from assembly_sim import pose as P
from assembly_sim.assembly import Assembly
from assembly_sim.camera import Camera
from assembly_sim.manual.lines import (
    DEFAULT_STYLE,
    Compositor,
    LineStyle,
    downsample_lines,
    part_layers,
    supersampled,
)
from assembly_sim.manual.manual import Manual

INK = 128  # a pixel darker than this is a line
MIN_INK = 10  # fewer new line pixels than this (a part hidden in its step) are not compared


@dataclass(frozen=True)
class ImageFitConfig:
    """Settings of :func:`fit_to_manual` (pixels of the manual's images).

    Attributes:
        window_px: the largest shift tried along each image axis.
        coarse_px: the shifts are searched on a grid this coarse, then to the pixel around the best.
        truncate_px: a line pixel farther than this from the other drawing's lines costs this much
            (an occluded or missing line costs a bounded amount).
        accept_px: a part moves only when its best match costs less than this (a good match) ...
        margin_px: ... and at least this much less than where it was.
        turn_px: a part matching no better than this, shifted or not, is tried in the 23 other
            square turns of its axes (about its canonical origin), then in the tilts ...
        turn_margin_px: ... and turned (tilted) when one matches at least this much better.
        tilt_deg: the tilts tried: by each of these angles (degrees) either way about each of
            the world's axes, about the part's centre, from its pose after the square turns
            (empty: none).
    """

    window_px: int = 24
    coarse_px: int = 3
    truncate_px: float = 8.0
    accept_px: float = 4.0
    margin_px: float = 0.3
    turn_px: float = 1.0
    turn_margin_px: float = 0.5
    tilt_deg: tuple[float, ...] = (5.0, 10.0, 20.0)

    def __post_init__(self) -> None:
        if self.window_px < 1 or self.coarse_px < 1:
            raise ValueError("window_px and coarse_px must be at least 1")
        if not (self.truncate_px > 0 and self.accept_px > 0):
            raise ValueError("truncate_px and accept_px must be positive")
        if min(self.margin_px, self.turn_px, self.turn_margin_px) < 0:
            raise ValueError("margin_px, turn_px and turn_margin_px must not be negative")
        if not all(0 < d < 90 for d in self.tilt_deg):
            raise ValueError(f"tilt_deg must lie in (0, 90), got {self.tilt_deg}")


DEFAULT_IMAGE_FIT = ImageFitConfig()


@dataclass
class ImageFit:
    """Result of :func:`fit_to_manual`.

    Attributes:
        poses: ``(N, 7)`` the poses, fitted.
        shifts_px: ``(N, 2)`` image shift ``(du, dv)`` applied to each part (zeros: not shifted).
        turned: ``(N,)`` bool: the parts given a square turn.
        tilted: ``(N,)`` bool: the parts tilted.
        cost_before: ``(N,)`` match cost of each part's new ink at its predicted pose (pixels;
            NaN where it was not fitted: a multi-part step, or no new ink on either side).
        cost_after: ``(N,)`` the same at the fitted pose.
    """

    poses: np.ndarray
    shifts_px: np.ndarray
    turned: np.ndarray
    tilted: np.ndarray
    cost_before: np.ndarray
    cost_after: np.ndarray

    @property
    def moved(self) -> np.ndarray:
        """``(N,)`` bool: the parts the fit moved (shifted, turned or tilted)."""
        return np.any(self.shifts_px != 0, axis=1) | self.turned | self.tilted


def _padding(config: ImageFitConfig) -> int:
    """How far the shifts tried reach at most: the margin the distance maps are padded with."""
    return config.window_px + config.coarse_px


def _truncated_distances(mask: np.ndarray, config: ImageFitConfig) -> np.ndarray:
    """The distance of every pixel to ``mask``'s lines, truncated, padded with the truncation (a
    pixel shifted off the image costs it) and raveled."""
    pad = _padding(config)
    truncate = config.truncate_px
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    out = np.full((mask.shape[0] + 2 * pad, mask.shape[1] + 2 * pad), truncate)
    if len(rows) == 0:
        out[pad:-pad, pad:-pad] = np.minimum(distance_transform_edt(~mask), truncate)
        return out.ravel()
    # Farther than the truncation from every line pixel, a pixel costs the truncation: the
    # distances are needed only in the lines' bounding box grown by it (the same values).
    grow = int(np.ceil(truncate)) + 1
    r0, r1 = max(rows[0] - grow, 0), min(rows[-1] + grow + 1, mask.shape[0])
    c0, c1 = max(cols[0] - grow, 0), min(cols[-1] + grow + 1, mask.shape[1])
    out[pad + r0:pad + r1, pad + c0:pad + c1] = np.minimum(
        distance_transform_edt(~mask[r0:r1, c0:c1]), truncate)
    return out.ravel()


class LineTarget:
    """A line mask ``(H, W)`` that many drawings are matched against (:func:`best_shift`), with
    what each match reads of it computed once: its truncated distance map and its line pixels."""

    def __init__(self, mask: np.ndarray, config: ImageFitConfig):
        self.mask, self.config = mask, config
        self.distances = _truncated_distances(mask, config)
        pad = _padding(config)
        self.width = mask.shape[1] + 2 * pad  # of the padded image
        pixels = np.argwhere(mask) + pad  # (M, 2) rows, columns in the padded image
        self.flat_pixels = pixels[:, 0] * self.width + pixels[:, 1]


def best_shift(predicted: np.ndarray, manual: np.ndarray | LineTarget,
               config: ImageFitConfig) -> tuple[float, float, np.ndarray]:
    """How well the line mask ``predicted`` ``(H, W)`` matches ``manual`` ``(H, W)``, unmoved and
    at its best shift: ``(cost at zero shift, best cost, best shift (du, dv))``.

    The cost of a shift is the mean truncated distance from the shifted predicted line pixels to
    the manual's lines plus that from the manual's line pixels to the shifted predicted lines.
    ``manual`` may come as a :class:`LineTarget` (made with the same ``config``) when it is matched
    against many drawings.
    """
    target = manual if isinstance(manual, LineTarget) else LineTarget(manual, config)
    if target.config != config:
        raise ValueError("the LineTarget was made with other settings")
    to_manual, to_predicted = target.distances, _truncated_distances(predicted, config)
    width = target.width
    ours = np.argwhere(predicted) + _padding(config)  # (M, 2) rows, columns

    def costs(shifts: np.ndarray) -> np.ndarray:
        """``(K,)`` costs of integer shifts ``(K, 2)`` (du, dv)."""
        offset = (shifts[:, 1] * width + shifts[:, 0]).astype(np.int64)[:, None]
        forward = to_manual[(ours[:, 0] * width + ours[:, 1])[None] + offset].mean(axis=1)
        backward = to_predicted[target.flat_pixels[None] - offset].mean(axis=1)
        return forward + backward

    def grid(centre: np.ndarray, reach: int, step: int) -> np.ndarray:
        axis = np.arange(-reach, reach + 1, step, dtype=np.float64)
        return centre + np.stack(np.meshgrid(axis, axis), axis=-1).reshape(-1, 2)

    before = float(costs(np.zeros((1, 2)))[0])
    coarse = grid(np.zeros(2), config.window_px, config.coarse_px)
    centre = coarse[int(np.argmin(costs(coarse)))]
    fine = grid(centre, config.coarse_px - 1, 1)
    found = costs(fine)
    k = int(np.argmin(found))
    return before, float(found[k]), fine[k]


def new_ink(manual: Manual) -> np.ndarray:
    """``(S, H, W)`` bool: the line pixels each step's image has that the image before has not."""
    lines = manual.images < INK
    out = lines.copy()
    out[1:] &= ~lines[:-1]
    return out


def manual_style(manual: Manual) -> LineStyle:
    """The line style the manual was drawn with (its metadata), or the default."""
    style = manual.metadata.get("style") or {}
    fields = {k: style[k] for k in ("supersample", "line_width", "crease_deg", "gap_px") if k in style}
    return LineStyle(**fields) if fields else DEFAULT_STYLE


def line_pixels(comp: Compositor, style: LineStyle) -> np.ndarray:
    """``(H, W)`` bool: the line pixels of ``comp`` at the output resolution."""
    return downsample_lines(comp.line_mask(style), int(style.supersample)) < INK


def draw_parts(comp: Compositor, assembly: Assembly, parts: list[int], poses: np.ndarray, fine: Camera,
         style: LineStyle) -> None:
    """Composite ``parts`` of ``assembly`` at ``poses`` ``(N, 7)`` into ``comp``, in that order."""
    if parts:
        layers = part_layers([assembly.world_vertices(i, poses) for i in parts],
                             [assembly.parts[i].faces for i in parts], fine, style)
        for i, layer in zip(parts, layers, strict=True):
            comp.add(layer, i)


def square_turns(pose: np.ndarray) -> Iterator[np.ndarray]:
    """``pose`` ``(7,)`` in the 23 other square turns of the part's axes (about its canonical
    origin)."""
    rot = P.quat_to_matrix(pose[3:])
    for turn in P.CUBE_ROTATIONS[1:]:
        yield np.r_[pose[:3], P.matrix_to_quat(rot @ turn)]


def _tilts(pose: np.ndarray, centre: np.ndarray, degrees: tuple[float, ...]) -> Iterator[np.ndarray]:
    """``pose`` ``(7,)`` tilted by each of ``degrees`` either way about each world axis through
    ``centre`` ``(3,)``."""
    for axis in np.eye(3):
        for deg in degrees:
            for sign in (1.0, -1.0):
                q = P.axis_angle_to_quat(axis * np.radians(sign * deg))
                about = np.r_[centre - P.quat_to_matrix(q) @ centre, q]
                yield P.compose(about, pose)


def _better_pose(trials: Iterable[np.ndarray], match: tuple, base: Compositor, assembly: Assembly,
                 i: int, drawn: np.ndarray, fine: Camera, style: LineStyle, shown: np.ndarray,
                 manual_new: LineTarget, config: ImageFitConfig) -> tuple | None:
    """The trial pose of part ``i`` whose new ink matches ``manual_new`` best, when clearly better
    than ``match`` (:func:`best_shift`'s) and good: ``(its match, the pose, the compositor with
    the part drawn there, its line pixels)``, or None. ``base``: the view before part ``i``;
    ``shown``: the previous step's line pixels; ``drawn`` ``(N, 7)``: the poses the other parts
    are drawn at."""
    best = None
    for pose in trials:
        comp, trial = base.copy(), drawn.copy()
        trial[i] = pose
        draw_parts(comp, assembly, [i], trial, fine, style)
        lines = line_pixels(comp, style)
        trial_new = lines & ~shown
        if trial_new.sum() < MIN_INK:
            continue
        found = best_shift(trial_new, manual_new, config)
        if found[1] < min(min(match[:2]) - config.turn_margin_px, config.accept_px):
            match, best = found, (found, pose, comp, lines)
    return best


def fit_to_manual(
    assembly: Assembly,
    manual: Manual,
    poses: np.ndarray,
    part_steps: np.ndarray,
    config: ImageFitConfig | None = None,
) -> ImageFit:
    """Fit each part of a predicted assembly to its step's drawing: a square turn or a tilt when
    that matches clearly better, then a slide in the image plane.

    Args:
        assembly: the parts (their meshes; ground-truth poses are not read).
        manual: the assembly's manual: its step images and cameras (not its step contents).
        poses: ``(N, 7)`` predicted poses.
        part_steps: ``(N,)`` the predicted step of each part (indices into the manual's steps).
        config: the settings (default :class:`ImageFitConfig`).
    Returns:
        An :class:`ImageFit`.
    """
    cfg = config or ImageFitConfig()
    poses = np.array(poses, dtype=np.float64)
    part_steps = np.asarray(part_steps, dtype=np.int64)
    n = assembly.n_parts
    if poses.shape != (n, 7) or part_steps.shape != (n,):
        raise ValueError(f"expected ({n}, 7) poses and ({n},) steps, got {poses.shape}, {part_steps.shape}")
    if n and (part_steps.min() < 0 or part_steps.max() >= manual.n_steps):
        raise ValueError(f"steps must be in 0..{manual.n_steps - 1}")
    style = manual_style(manual)
    shifts, turned, tilted = np.zeros((n, 2)), np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
    before, after = np.full(n, np.nan), np.full(n, np.nan)
    # Each part is drawn as predicted, or turned or tilted, but not shifted (``drawn``): a step's drawing
    # never changes once the next step is compared. As in the manual, a view's compositor holds
    # every part of the steps before (added when the view is next used), and a step's new ink is
    # what its image has that the previous step's image, from whichever view, has not.
    drawn = poses.copy()
    views: dict[int, tuple[Compositor, int]] = {}  # per view: its compositor, the steps it holds
    previous = np.zeros((manual.images.shape[1], manual.images.shape[2]), dtype=bool)
    ink = new_ink(manual)
    for k in range(manual.n_steps):
        parts = [int(i) for i in np.flatnonzero(part_steps == k)]
        view, camera = manual.views[k], manual.cameras[k]
        fine = supersampled(camera, int(style.supersample))
        comp, done = views.get(view) or (Compositor(fine.height, fine.width), 0)
        # A multi-view manual's view comes back: the steps drawn in other views since, in order.
        earlier = sorted((int(i) for i in np.flatnonzero((part_steps >= done) & (part_steps < k))),
                         key=lambda i: (part_steps[i], i))
        draw_parts(comp, assembly, earlier, drawn, fine, style)
        manual_new = ink[k]
        shown = previous  # the previous step's image
        if len(parts) != 1:
            draw_parts(comp, assembly, parts, drawn, fine, style)
            views[view], previous = (comp, k + 1), line_pixels(comp, style)
            continue
        i = parts[0]
        base = comp.copy()  # this view before part i, for its turned and tilted trials
        draw_parts(comp, assembly, [i], drawn, fine, style)
        views[view], previous = (comp, k + 1), line_pixels(comp, style)
        new = previous & ~shown
        if new.sum() < MIN_INK or manual_new.sum() < MIN_INK:
            continue
        target = LineTarget(manual_new, cfg)  # read once for every trial of part i
        match = best_shift(new, target, cfg)
        before[i] = match[0]
        # A part matching poorly: its square turns, then, if still poor, tilts of where they left it.
        for changed in (turned, tilted):
            if min(match[:2]) <= cfg.turn_px:
                break
            trials = (square_turns(poses[i]) if changed is turned else
                      _tilts(poses[i], assembly.world_vertices(i, poses).mean(axis=0), cfg.tilt_deg))
            better = _better_pose(trials, match, base, assembly, i, drawn, fine, style, shown,
                                  target, cfg)
            if better is not None:
                match, pose, comp, previous = better
                poses[i], drawn[i], changed[i] = pose, pose, True
                views[view] = (comp, k + 1)
        cost0, cost1, shift = match
        after[i] = cost0
        if cost1 < min(cfg.accept_px, cost0 - cfg.margin_px):
            # The shift at the part's depth, in the camera frame, then in the world.
            depth = float(camera.project(assembly.world_vertices(i, poses).mean(axis=0)[None])[1][0])
            intr = camera.intrinsic
            move = np.array([shift[0] / intr[0, 0] * depth, shift[1] / intr[1, 1] * depth, 0.0])
            poses[i, :3] += camera.extrinsic[:3, :3].T @ move
            shifts[i], after[i] = shift, cost1
    return ImageFit(poses, shifts, turned, tilted, before, after)
