"""``python -m mesh.analysis --synthetic N --out DIR [--json]``: analyse a synthetic study.

Runs the whole report pipeline before the study server exists; with a database use
``mesh study analyze --db URL --out DIR`` instead.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from mesh.analysis.options import ETA_SQUARED_KINDS, GG_RULES, KEY_PRESS_STATS, AnalysisOptions
from mesh.analysis.report import analyze
from mesh.analysis.sphericity import MAUCHLY_APPROXIMATIONS
from mesh.analysis.synthetic import demo_study
from mesh.errors import MeshError


def add_option_arguments(ap: argparse.ArgumentParser) -> None:
    """The :class:`AnalysisOptions` flags (the same as ``mesh study analyze``'s)."""
    d = AnalysisOptions()
    ap.add_argument("--alpha", type=float, default=d.alpha, help="significance level (default 0.05)")
    ap.add_argument(
        "--gg", choices=GG_RULES, default=d.gg, help="Greenhouse-Geisser correction (default mauchly)"
    )
    ap.add_argument(
        "--mauchly",
        choices=MAUCHLY_APPROXIMATIONS,
        default=d.mauchly,
        help="Mauchly chi-square approximation (default second-order)",
    )
    ap.add_argument(
        "--key-press-stat",
        choices=KEY_PRESS_STATS,
        default=d.key_press_stat,
        help="key-press outlier rule on the mean per round or the total (default mean)",
    )
    ap.add_argument(
        "--eta-squared",
        choices=ETA_SQUARED_KINDS,
        default=d.eta_squared,
        help="the eta squared report.md prints (default partial, the paper's)",
    )


def options_from_args(args: argparse.Namespace) -> AnalysisOptions:
    """:class:`AnalysisOptions` from :func:`add_option_arguments`' flags."""
    return AnalysisOptions(
        alpha=args.alpha,
        gg=args.gg,
        mauchly=args.mauchly,
        key_press_stat=args.key_press_stat,
        eta_squared=args.eta_squared,
    )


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
    add_option_arguments(ap)
    args = ap.parse_args(argv)

    source = {
        "kind": "synthetic study",
        "location": f"mesh.analysis.synthetic.demo_study({args.synthetic}, seed={args.seed})",
    }
    try:
        options = options_from_args(args)
    except MeshError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    try:
        result = analyze(
            demo_study(args.synthetic, args.seed),
            args.out,
            figures=not args.no_figures,
            source=source,
            options=options,
        )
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
