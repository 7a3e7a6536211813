"""Does a step's drawing pin a part's depth? A probe behind a fit that ``predict`` does not use.

Each part of each prediction is moved along its line of sight from its step's camera (through
its centre, so its image stays put), within ``--reach`` either way, and drawn over the parts of
the earlier steps as the manual draws them (:mod:`assembly_sim.manual.image_fit`'s new ink, at
no shift). The move whose new ink matches the manual's best is compared with the move to the
ground-truth depth. Prints, for the parts that miss PA and for those that pass, the median
distance to their true depth before and after that move (26 real products, ground-truth order,
after the image fit: 0.129 -> 0.116 for 55 parts and 0.021 -> 0.026 for 199; the README's
"third way")::

    assembly-sim predict data/real --checkpoint model/checkpoints/manual_pa_cpu.safetensors \\
        --order gt --out real_gt.json
    python scripts/probe_depth_from_drawing.py data/real real_gt.json

Only manuals whose every step adds one part are read (the order then gives each part's step).
"""

from __future__ import annotations

import argparse

import numpy as np
from tqdm import tqdm

from assembly_sim import pose as P
from assembly_sim.datasets.opener import load_dataset
from assembly_sim.manual import Manual
from assembly_sim.manual.image_fit import (
    DEFAULT_IMAGE_FIT,
    MIN_INK,
    best_shift,
    draw_parts,
    line_pixels,
    manual_style,
    new_ink,
)
from assembly_sim.manual.lines import Compositor, supersampled
from assembly_sim.metrics import PA_THRESHOLD, assembly_metrics, match_points
from assembly_sim.predictions_file import read_predictions


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data", help="dataset folder with rendered manuals")
    ap.add_argument("predictions", help="predictions file with orders")
    ap.add_argument("--reach", type=float, default=0.25, help="largest move tried either way")
    ap.add_argument("--step", type=float, default=0.025, help="spacing of the moves tried")
    args = ap.parse_args()
    ds = load_dataset(args.data, max_parts=64)
    predictions = read_predictions(args.predictions).predictions
    moves = np.arange(-args.reach, args.reach + 1e-9, args.step)
    before, after, missed = [], [], []
    for aid in tqdm(ds.ids, desc="probe", unit="asm"):
        asm, pred = ds.get(aid), predictions[aid]
        can = asm.canonical_points()
        part_cd = np.asarray(assembly_metrics(asm, pred.poses, pred.order)["part_cd"])
        perm = match_points(P.apply_pose(pred.poses, can), P.apply_pose(asm.poses, can), asm.groups)
        manual = Manual.load(ds.assembly_dir(aid) / "manual")
        style, ink = manual_style(manual), new_ink(manual)
        if manual.n_steps != asm.n_parts:
            continue  # the order gives the steps only when each step adds one part
        for k, i in enumerate(pred.order):
            camera = manual.cameras[k]
            fine = supersampled(camera, int(style.supersample))
            base = Compositor(fine.height, fine.width)
            draw_parts(base, asm, list(pred.order[:k]), pred.poses, fine, style)
            shown = line_pixels(base, style)
            centre = asm.world_vertices(i, pred.poses).mean(axis=0)
            ray = (centre - camera.eye) / np.linalg.norm(centre - camera.eye)
            j = int(np.flatnonzero(perm == i)[0])  # the ground-truth part it was matched to
            true_move = float((asm.world_vertices(j, asm.poses).mean(axis=0) - centre) @ ray)
            costs = []
            for t in moves:
                trial = pred.poses.copy()
                trial[i, :3] += t * ray
                comp = base.copy()
                draw_parts(comp, asm, [i], trial, fine, style)
                drawn = line_pixels(comp, style) & ~shown
                costs.append(best_shift(drawn, ink[k], DEFAULT_IMAGE_FIT)[0]
                             if drawn.sum() >= MIN_INK and ink[k].sum() >= MIN_INK else np.inf)
            if not np.isfinite(costs).any():
                continue
            before.append(abs(true_move))
            after.append(abs(true_move - moves[int(np.argmin(costs))]))
            missed.append(part_cd[j] > PA_THRESHOLD)
    before, after, missed = np.array(before), np.array(after), np.array(missed)
    for name, rows in (("miss PA", missed), ("pass PA", ~missed)):
        print(f"{rows.sum():4d} parts that {name}: median distance to their true depth "
              f"{np.median(before[rows]):.3f} -> {np.median(after[rows]):.3f} after the best-matching move")


if __name__ == "__main__":
    main()
