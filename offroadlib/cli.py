"""Command-line entry point: ``python -m offroadlib COMMAND ...``.

Commands are registered below by module path and imported only when run, so ``validate`` does not
pay for importing torch. Each command module exposes ``add_arguments(parser)`` and ``run(args) -> int``.
A user error (:class:`~offroadlib.errors.OffroadError`) is printed as one line, without a traceback,
and the process exits 1.
"""
from __future__ import annotations

import argparse
import importlib
import sys
from typing import Optional, Sequence

from .errors import OffroadError

# name -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "validate": ("offroadlib.commands.validate", "validate a data manifest and print a summary"),
    "synth": ("offroadlib.commands.synth", "generate a synthetic off-road dataset and its manifest"),
    "train": ("offroadlib.commands.train", "train the patch encoder on a manifest's anchors"),
    "import": ("offroadlib.commands.import_data", "turn a dataset folder (rugd, rellis3d, orfd, folder) into a manifest"),
    "anchors": ("offroadlib.commands.anchors", "simulate or import anchors (LabelMe, COCO, CVAT, Label Studio)"),
    "study": ("offroadlib.commands.study", "run the numbered notebooks as a parameterised report"),
    "bench": ("offroadlib.commands.bench", "benchmarks: dense segmentation, training step, BEV accumulation"),
    "segment": ("offroadlib.commands.segment", "segment every frame of a drive with a trained run folder"),
    "map": ("offroadlib.commands.map", "build the BEV map of a segmented drive (grid_map layers, PNG, PLY)"),
    "evaluate": ("offroadlib.commands.evaluate", "score a trained run folder on a manifest's own anchors and masks"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m offroadlib", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_, help_) in COMMANDS.items():
        sub.add_parser(name, help=help_, add_help=False)
    return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help") or argv[0] not in COMMANDS:
        parser = build_parser()
        if argv and argv[0] not in ("-h", "--help"):
            parser.print_usage(sys.stderr)
            print(f"error: unknown command '{argv[0]}' (choose from {', '.join(COMMANDS)})", file=sys.stderr)
            return 2
        parser.print_help()
        return 0
    name, rest = argv[0], argv[1:]
    module = importlib.import_module(COMMANDS[name][0])
    parser = argparse.ArgumentParser(prog=f"python -m offroadlib {name}", description=COMMANDS[name][1])
    module.add_arguments(parser)
    args = parser.parse_args(rest)
    try:
        return int(module.run(args) or 0)
    except OffroadError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `validate M | head`: the reader went away, not an error of ours
        import os

        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
