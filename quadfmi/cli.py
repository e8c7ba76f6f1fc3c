"""Command line: a thin layer over the library functions.

    quadfmi build [--out DIR] [--force]
    quadfmi run SSP [--parameter-set NAME] [--stop-time T] [--step H] [--out DIR]
    quadfmi stability [SSP --parameter-set NAME] [--json FILE] [--out DIR]
    quadfmi sweep SSP [--parameter-set NAME] --vary comp.var=... | --sample comp.var=... [--out DIR]
"""

from __future__ import annotations

import argparse
import sys


class UserError(Exception):
    """A problem with the user's input: printed as one line, exit status 2."""


def _cmd_build(args: argparse.Namespace) -> int:
    from quadfmi.build import build

    for name, path in build(args.out, force=args.force, verbose=True).items():
        print(f"{name}: {path}")
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from quadfmi.run import run_cli

    return run_cli(args)


def _cmd_stability(args: argparse.Namespace) -> int:
    from quadfmi.analysis import stability_cli

    return stability_cli(args)


def _cmd_sweep(args: argparse.Namespace) -> int:
    from quadfmi.sweep import sweep_cli

    return sweep_cli(args)


def make_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="quadfmi", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("build", help="build the FMUs and SSP archives")
    p.add_argument("--out", default="build", help="output folder (default: build)")
    p.add_argument("--force", action="store_true", help="rebuild everything")
    p.set_defaults(func=_cmd_build)

    p = sub.add_parser("run", help="co-simulate a formation from its SSP")
    p.add_argument("ssp", help="an .ssp archive, or a source folder under ssp/ (built first)")
    p.add_argument("--parameter-set", default=None, help="parameter set name (default: the first)")
    p.add_argument("--stop-time", type=float, default=None, help="stop time in s (default: the SSD's DefaultExperiment)")
    p.add_argument("--step", type=float, default=None, help="communication step in s (default: the SSD's)")
    p.add_argument("--out", default=None, help="results folder (default: results/<ssp>-<set>)")
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser("stability", help="stability analysis of the error dynamics (13)")
    p.add_argument("ssp", nargs="?", default=None, help="SSP to read the parameters from")
    p.add_argument("--parameter-set", default=None, help="parameter set name")
    p.add_argument("--json", default=None, help="write the analysis as JSON to this file")
    p.add_argument("--out", default=None, help="folder for the figures")
    p.set_defaults(func=_cmd_stability)

    p = sub.add_parser("sweep", help="parameter sweep or Monte Carlo study on Dask (docs/sweeps.md)")
    p.add_argument("ssp", help="an .ssp archive, or a source folder under ssp/ (built first)")
    p.add_argument("--parameter-set", default=None, help="parameter set every run starts from")
    p.add_argument("--vary", action="append", default=[], metavar="COMP.VAR=START:STOP:NUM|V1,V2,...",
                   help="a grid axis (repeatable: the runs cover the full grid)")
    p.add_argument("--sample", action="append", default=[], metavar="COMP.VAR=uniform:A:B|normal:MU:SIGMA",
                   help="a sampled variable (repeatable), drawn --samples times")
    p.add_argument("--samples", type=int, default=None, help="number of draws of the --sample variables")
    p.add_argument("--seed", type=int, default=0, help="seed of the draws (default: 0)")
    p.add_argument("--stop-time", type=float, default=None, help="stop time in s (default: the SSD's)")
    p.add_argument("--step", type=float, default=None, help="communication step in s (default: the SSD's)")
    p.add_argument("--out", default=None, help="output folder (default: results/sweep-<ssp>-<set>); "
                   "rerun with the same folder to resume")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS", help="an existing Dask scheduler (tcp://host:port)")
    p.add_argument("--workers", type=int, default=None, help="worker processes of the local cluster (default: one per core)")
    p.add_argument("--collision-distance", type=float, default=0.1, help="a pair closer than this (m) has collided")
    p.add_argument("--metric", default="min_distance", help="the sweep.csv column the figure shows")
    p.set_defaults(func=_cmd_sweep)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = make_parser().parse_args(argv)
    try:
        return args.func(args)
    except UserError as exc:
        print(f"quadfmi {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
