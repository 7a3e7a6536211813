"""Draw what the image fit does: predicted assemblies over their manual's last step, before and after.

For each assembly: the manual's last step (every part), then the prediction without the fit
(red) and with it (blue), each drawn from the manual's camera over the manual's lines (grey).

    python scripts/render_docs_image_fit.py data/real raw.json fitted.json \\
        --ids bench_hemnes desk_alex --out docs/image_fit.png

``raw.json`` from ``assembly-sim predict ... --no-image-fit``, ``fitted.json`` without it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from assembly_sim import atomic_io
from assembly_sim.datasets.opener import load_dataset
from assembly_sim.manual import Manual, render_assembly
from assembly_sim.manual.image_fit import INK
from assembly_sim.manual.manual import png_bytes
from assembly_sim.predictions_file import read_predictions
from assembly_sim.report.plots import labelled


def overlay(manual_lines: np.ndarray, drawn: np.ndarray, color: tuple[int, int, int]) -> np.ndarray:
    """``(H, W, 3)``: the manual's line mask in light grey, ``drawn``'s lines in ``color`` on top."""
    out = np.full((*manual_lines.shape, 3), 255, dtype=np.uint8)
    out[manual_lines] = (185, 185, 185)
    out[drawn] = color
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset")
    ap.add_argument("raw", help="predictions without the image fit")
    ap.add_argument("fitted", help="predictions with the image fit")
    ap.add_argument("--ids", nargs="+", required=True, help="assembly ids, one row each")
    ap.add_argument("--out", required=True, help="PNG to write")
    args = ap.parse_args()
    ds = load_dataset(args.dataset)
    raw, fitted = read_predictions(args.raw).predictions, read_predictions(args.fitted).predictions
    rows = []
    for assembly_id in args.ids:
        if assembly_id not in raw or assembly_id not in fitted:
            print(f"{assembly_id}: not in both predictions files", file=sys.stderr)
            return 2
        asm = ds.get(assembly_id)
        manual = Manual.load(ds.assembly_dir(assembly_id) / "manual")
        last = manual.images[-1] < INK
        cells = [labelled(np.repeat(manual.images[-1][..., None], 3, axis=2), f"{assembly_id}: manual")]
        for name, preds, color in (("network", raw, (220, 40, 40)), ("+ image fit", fitted, (30, 90, 220))):
            drawing, _ = render_assembly(asm, preds[assembly_id].poses, camera=manual.cameras[-1])
            cells.append(labelled(overlay(last, drawing < INK, color), name))
        rows.append(np.concatenate(cells, axis=1))
    out = Path(args.out)
    atomic_io.write_bytes(out, png_bytes(np.concatenate(rows, axis=0)))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
