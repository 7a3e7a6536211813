"""Save contact sheets of procedural furniture, to look at every template.

One PNG per category: a row per template, a column per seed, each assembly drawn by the
manual renderer from view 0 (the line drawing the network sees), parts tinted by equivalence
group, with its part count and how many parts are concave (volume at most 85 % of the convex
hull's) under it.

    python scripts/preview_procedural.py --out docs/procedural --seeds 5
"""

from __future__ import annotations

import argparse
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from tqdm import tqdm  # noqa: E402

from assembly_sim.datasets import procedural  # noqa: E402
from assembly_sim.geometry.primitives import Mesh  # noqa: E402
from assembly_sim.geometry.solids import convexity  # noqa: E402
from assembly_sim.manual.preview import preview_image  # noqa: E402

CONCAVE = 0.85  # a part is clearly concave when its volume is at most this fraction of its hull's


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="procedural_preview", help="folder for the PNGs")
    ap.add_argument("--seeds", type=int, default=4, help="assemblies per template")
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--size", type=int, default=260, help="pixels per drawing")
    ap.add_argument("--category", default="all", help=f"one of {', '.join(procedural.CATEGORIES)} or all")
    args = ap.parse_args()
    if args.category != "all" and args.category not in procedural.CATEGORIES:
        ap.error(f"unknown category {args.category!r}; choose from {', '.join(procedural.CATEGORIES)} or all")
    os.makedirs(args.out, exist_ok=True)
    cats = procedural.CATEGORIES if args.category == "all" else (args.category,)
    for cat in cats:
        names = procedural.TEMPLATES[cat]
        fig = plt.figure(figsize=(2.0 * args.seeds, 2.1 * len(names)))
        jobs = [(r, t, k) for r, t in enumerate(names) for k in range(args.seeds)]
        for r, t, k in tqdm(jobs, desc=cat):
            asm = procedural.generate(cat, args.first_seed + k, template=t)
            concave = sum(convexity(Mesh(p.vertices, p.faces)) <= CONCAVE for p in asm.parts)
            ax = fig.add_subplot(len(names), args.seeds, r * args.seeds + k + 1)
            ax.imshow(preview_image(asm, args.size))
            ax.set_xticks([])
            ax.set_yticks([])
            for side in ax.spines.values():
                side.set_visible(False)
            ax.set_xlabel(f"seed {args.first_seed + k}: {asm.n_parts} parts, {concave} concave", fontsize=7)
            if k == 0:
                ax.set_ylabel(t, fontsize=10)
        fig.tight_layout()
        path = os.path.join(args.out, f"{cat}.png")
        fig.savefig(path, dpi=80)
        plt.close(fig)
        print(path)


if __name__ == "__main__":
    main()
