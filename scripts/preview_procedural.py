"""Save a picture of a few procedural furniture per template, to look at them.

One PNG per category: a row per template, a column per seed, each part in its own colour,
seen from the front-right (the front faces -Y).

    python scripts/preview_procedural.py --out /tmp/preview --seeds 4
"""

from __future__ import annotations

import argparse
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402
from tqdm import tqdm  # noqa: E402

from assembly_sim.datasets import procedural  # noqa: E402


def draw(ax, d: procedural.Design) -> None:
    """Draw a design's parts on a 3D axis with equal scaling."""
    cmap = plt.get_cmap("tab20")
    allv = np.concatenate([v for v, _ in d.meshes])
    # One collection for all faces, so matplotlib depth-sorts faces across parts, not whole parts.
    tris = np.concatenate([v[f] for v, f in d.meshes])
    colours = np.concatenate([np.tile(cmap(i % 20), (len(f), 1)) for i, (_, f) in enumerate(d.meshes)])
    ax.add_collection3d(Poly3DCollection(tris, facecolor=colours, edgecolor=(0, 0, 0, 0.3), linewidth=0.15))
    lo, hi = allv.min(axis=0), allv.max(axis=0)
    c, r = (lo + hi) / 2, (hi - lo).max() / 2
    ax.set_xlim(c[0] - r, c[0] + r)
    ax.set_ylim(c[1] - r, c[1] + r)
    ax.set_zlim(lo[2], lo[2] + 2 * r)
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=18, azim=-62)
    ax.set_axis_off()
    ax.set_title(f"seed {d.seed}: {d.n_parts} parts", fontsize=7)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="procedural_preview", help="folder for the PNGs")
    ap.add_argument("--seeds", type=int, default=4, help="assemblies per template")
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--category", default="all", help="chair, table, storage or all")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    cats = procedural.CATEGORIES if args.category == "all" else (args.category,)
    for cat in cats:
        names = procedural.TEMPLATES[cat]
        fig = plt.figure(figsize=(2.2 * args.seeds, 2.2 * len(names)))
        jobs = [(r, t, k) for r, t in enumerate(names) for k in range(args.seeds)]
        for r, t, k in tqdm(jobs, desc=cat):
            d = procedural.design(cat, args.first_seed + k, template=t)
            ax = fig.add_subplot(len(names), args.seeds, r * args.seeds + k + 1, projection="3d")
            draw(ax, d)
            if k == 0:
                ax.text2D(-0.1, 0.5, t, transform=ax.transAxes, rotation=90, va="center", fontsize=9)
        fig.tight_layout()
        path = os.path.join(args.out, f"{cat}.png")
        fig.savefig(path, dpi=110)
        plt.close(fig)
        print(path)


if __name__ == "__main__":
    main()
