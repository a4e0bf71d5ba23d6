"""``python -m offroadlib study``: run the numbered notebooks as a parameterised report.

Examples::

    python -m offroadlib study --profile quick --data data --out runs/quick
    python -m offroadlib study --profile tiny --out runs/tiny --set steps=5 --only 02 03 --resume
    python -m offroadlib study --profile quick --only-data --data data
    python -m offroadlib study --profile quick --manifest my/manifest.yaml --out runs/mine
    python -m offroadlib study --report-only --out runs/quick     # the report again, nothing run

With ``--manifest`` the first manifest trains (it needs anchors on ``train`` frames); scores that need
what a manifest lacks (masks, LiDAR, poses, a ground-truth map) are NaN and the notebooks say so.
A run stops at the first failing notebook (exit 1), naming it and the failing cell's error; rerun
with ``--resume`` after a fix and only that notebook and the later ones run again.
"""
from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--profile", default="quick", help="quick | paper | tiny, or a profile YAML file")
    parser.add_argument("--manifest", nargs="+", default=[], metavar="M",
                        help="your own manifests (instead of the synthetic subsets); the first one trains")
    parser.add_argument("--data", default="data", help="folder of the synthetic subsets (generated when absent)")
    parser.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                        help="override a profile parameter (repeatable); data.KEY for the data section")
    parser.add_argument("--out", default=None, help="run folder (default runs/<profile>)")
    parser.add_argument("--resume", action="store_true",
                        help="skip notebooks whose source, parameters and inputs are unchanged")
    parser.add_argument("--only", nargs="+", default=None, metavar="NOTEBOOK",
                        help="run only these notebooks (names or number prefixes, e.g. 04)")
    parser.add_argument("--only-data", action="store_true", help="only generate the synthetic data, then exit")
    parser.add_argument("--notebooks", default=None, help=argparse.SUPPRESS)
    parser.add_argument("--no-report", action="store_true", help="do not write report.html")
    parser.add_argument("--report-only", action="store_true",
                        help="run nothing: build report.html and README.md again from the run folder --out")


def run(args: argparse.Namespace) -> int:
    from ..study import plan, runner

    profile = plan.apply_overrides(plan.load_profile(args.profile), args.sets)
    if args.only_data:
        runner.prepare_data(profile["data"], args.data)
        return 0
    out = Path(args.out) if args.out else Path("runs") / str(profile["name"])
    if args.report_only:
        path = runner.rebuild_report(out)
        print(f"report: {path} ({path.stat().st_size / 1e6:.2f} MB)")
        return 0
    return runner.run_study(profile, out, data_dir=args.data, manifests=args.manifest, resume=args.resume,
                            only=args.only, notebooks_dir=args.notebooks or plan.DEFAULT_NOTEBOOKS,
                            report=not args.no_report, log=lambda s: print(s, flush=True))
