"""Regenerate the manual contact sheets shown in the docs (``docs/manual_{chair,table,storage}.png``).

    python scripts/render_docs_manuals.py [--out docs]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from assembly_sim import atomic_io
from assembly_sim.datasets import procedural
from assembly_sim.manual import contact_sheet, render_manual
from assembly_sim.manual.manual import png_bytes

# One generated furniture per category (seed chosen for a readable, mid-sized example).
EXAMPLES = {"chair": 8, "table": 9, "storage": 6}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="docs", help="folder to write the PNGs into")
    args = parser.parse_args()
    for category, seed in EXAMPLES.items():
        asm = procedural.generate(category, seed)
        manual = render_manual(asm)
        template = asm.metadata.get('template', category)
        title = f"{asm.id} ({template}, {asm.n_parts} parts): ground-truth manual"
        sheet = contact_sheet(manual, labels=[p.label for p in asm.parts], title=title)
        path = atomic_io.write_bytes(Path(args.out) / f"manual_{category}.png", png_bytes(sheet))
        print(f"{path}: {manual.n_steps} steps, {sheet.shape[1]}x{sheet.shape[0]}")


if __name__ == "__main__":
    main()
