"""``python -m mesh.analysis --synthetic N --out DIR [--json]``: analyse a synthetic study.

Runs the whole report pipeline before the study server exists; with a database use
``mesh study analyze --db URL --out DIR`` instead.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from mesh.errors import MeshError


def main(argv: list[str] | None = None) -> int:
    """Parse arguments, run :func:`mesh.analysis.report.analyze` on a paper-like synthetic study."""
    ap = argparse.ArgumentParser(
        prog="python -m mesh.analysis",
        description="Analyse a paper-like synthetic study (no database needed).",
    )
    ap.add_argument(
        "--synthetic", type=int, required=True, metavar="N", help="number of completing participants"
    )
    ap.add_argument("--out", type=Path, required=True, help="output folder (report.md, CSVs, figures/)")
    ap.add_argument("--seed", type=int, default=0, help="random seed of the synthetic study")
    ap.add_argument("--json", action="store_true", help="print the result as JSON")
    ap.add_argument("--no-figures", action="store_true", help="skip the PNG figures (faster)")
    args = ap.parse_args(argv)
    from mesh.analysis.report import analyze
    from mesh.analysis.synthetic import demo_study

    try:
        result = analyze(demo_study(args.synthetic, args.seed), args.out, figures=not args.no_figures)
    except MeshError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(result, indent=2, allow_nan=False))
    else:
        print(
            f"{result['n_included']}/{result['n_participants']} participants analysed; report: {args.out / 'report.md'}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
