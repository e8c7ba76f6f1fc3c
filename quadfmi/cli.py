"""Command line: a thin layer over the library functions.

    quadfmi [--version]
    quadfmi build [--out DIR] [--force] [--controllers native|python] [--platforms linux64,win64] [--verbose]
    quadfmi run SSP [--parameter-set NAME] [--start-value COMP.VAR=VALUE ...] [--stop-time T]
                    [--step H] [--out DIR] [--output-interval DT] [--outputs PATTERN ...]
                    [--results-format csv|npy] [--no-figures] [--figures-for QUAD ...] [--force]
                    [--no-report] [--animate] [--threads N] [--algorithm gauss-seidel|jacobi]
                    [--scenario FILE] [--engine master|libcosim|ecos|fmpy]
    quadfmi compare RESULTS_A RESULTS_B [--tolerance T] [--figure FILE | --no-figure] [--out DIR]
    quadfmi animate RESULTS_DIR [--out flight.mp4|flight.gif] [--fps N] [--speed X] [--view top|3d]
    quadfmi stability [SSP --parameter-set NAME] [--json FILE] [--out DIR] [--latency L[,L...]]
    quadfmi formation --quads N [--layout grid|vee|ring|disc] [--spacing S] [--watch K]
                      [--start mirrored|slots] [--path circle|line] [--to SHAPE]
                      [--transition-start T0] [--transition-duration TD] [--name NAME] [--radio] --out DIR
    quadfmi sweep SSP [--parameter-set NAME] --vary comp.var=... | --sample comp.var=... [--out DIR]
    quadfmi container SSP [--parameter-set NAME] [--fmi 2|3] [--quad NAME] [--out F.fmu]
                      [--schedule sequential|parallel]

Exit status: 0 done, 1 the simulation (or, for ``stability``, the verdict; for ``compare``, the
tolerance) failed, 2 a user
mistake (one line on stderr naming it; argparse's own usage errors too), 128 + the signal when
interrupted: 130 Ctrl-C (SIGINT), 143 SIGTERM, 129 SIGHUP (nothing staged nor unpacked is left);
141 when the reader of standard output goes away (``quadfmi stability | head``).
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import warnings

from quadfmi import __version__, defaults
from quadfmi.errors import SimulationError, UserError
from quadfmi.garbage import process_ends_with_command
from quadfmi.interrupts import INTERRUPTS, Interrupted, interrupts_held

__all__ = ["UserError", "main", "make_parser"]


def _cmd_build(args: argparse.Namespace) -> int:
    from quadfmi.build import build
    from quadfmi.output import check_writable_folder
    from quadfmi.paths import build_dir

    out = args.out or build_dir()
    check_writable_folder(out, "build folder")
    for name, path in build(out, force=args.force, verbose=args.verbose, controllers=args.controllers,
                            platforms=args.platforms).items():
        print(f"{name}: {path}")
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from quadfmi.run import run_cli

    return run_cli(args)


def _cmd_compare(args: argparse.Namespace) -> int:
    from quadfmi.compare import compare_cli

    return compare_cli(args)


def _cmd_animate(args: argparse.Namespace) -> int:
    """``quadfmi animate``, with ``quadfmi run``'s progress bar."""
    from quadfmi.progress import ProgressBar
    from quadfmi.views.animate import animate

    bar = ProgressBar()
    bar.ANNOUNCE = float("inf")          # the run's size announcement does not apply to frames
    path = animate(args.results_dir, out=args.out, fps=args.fps, speed=args.speed, view=args.view,
                   dpi=args.dpi, progress=bar)
    print(path)
    return 0


def _cmd_stability(args: argparse.Namespace) -> int:
    if args.latency is not None:
        # refused before the analysis and python-control load (a second and more)
        args.latency = parse_latencies(args.latency)
    from quadfmi.analysis import stability_cli

    return stability_cli(args)


def parse_latencies(text: str) -> list[int]:
    """``"1,20,50"`` -> ``[1, 20, 50]``: whole communication steps, each at least 1.

    Raises
    ------
    quadfmi.errors.UserError
        Anything else (``0``, ``-1``, ``1.5``, an empty item).
    """
    out = []
    for item in str(text).split(","):
        item = item.strip()
        if not item.isdigit() or int(item) < 1:
            raise UserError(f"--latency {text}: {item or 'an empty item'!s} is not a whole number of "
                            "communication steps >= 1 (e.g. --latency 1,20,100)")
        out.append(int(item))
    return out


def _cmd_formation(args: argparse.Namespace) -> int:
    from quadfmi.ssp.formations import generate_formation, with_radio
    from quadfmi.ssp.shows import LINE_PATH, show_formation
    from quadfmi.ssp.writer import roles, write_formation_folder

    start = args.start or ("slots" if args.to else "mirrored")
    path = LINE_PATH if args.path == "line" else None
    timing = dict(transition_start=args.transition_start, transition_duration=args.transition_duration)
    if args.to is None and timing != dict.fromkeys(timing):
        raise UserError("--transition-start and --transition-duration need --to (a show)")
    show = {} if args.to is None else dict(to=args.to, **{
        k: getattr(defaults, k.upper()) if v is None else v for k, v in timing.items()})
    try:
        if args.to is None:
            formation = generate_formation(args.quads, layout=args.layout, spacing=args.spacing,
                                           watch=args.watch, start=start, name=args.name, path=path)
        else:
            formation = show_formation(args.quads, layout=args.layout, spacing=args.spacing, watch=args.watch,
                                       start=start, name=args.name, path=path, **show)
    except ValueError as exc:
        raise UserError(str(exc)) from exc
    if args.radio:
        formation = with_radio(formation, name=args.name)
    folder = write_formation_folder(formation, args.out, quads=args.quads, layout=args.layout,
                                    spacing=args.spacing, watch=args.watch, start=start, radio=args.radio,
                                    path=args.path, **show)
    components = sum(len(roles(formation, quad)) for quad in formation.quads)
    print(f"{formation.name}: {len(formation.quads)} quads, {components} components, "
          f"parameter sets {', '.join(s.name for s in formation.parameter_sets)}: {folder}")
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    # Dask's import takes a second or two: a signal then lands once it is done, not inside one of
    # its class bodies (where Python turns the KeyboardInterrupt into a RuntimeError: exit 1, a traceback)
    with interrupts_held():
        from quadfmi.sweep import sweep_cli

    return sweep_cli(args)


def _cmd_container(args: argparse.Namespace) -> int:
    from quadfmi.container import container_cli

    return container_cli(args)


def _command(sub, name: str, summary: str, example: str) -> argparse.ArgumentParser:
    """The subcommand ``name``: ``summary`` its one-line description (in ``quadfmi --help`` too),
    ``example`` a command line shown under its options."""
    return sub.add_parser(name, help=summary, description=f"quadfmi {name}: {summary}.",
                          epilog=f"example:\n  {example}", formatter_class=argparse.RawDescriptionHelpFormatter)


def make_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="quadfmi", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    p = _command(sub, "build", "build the FMUs and SSP archives: FMI 2.0 in OUT/fmus and OUT/ssp, the same as "
                 "FMI 3.0 in OUT/fmi3/ (native controllers)", "quadfmi build --platforms linux64")
    p.add_argument("--out", help="output folder (default: $QUADFMI_BUILD_DIR, else the checkout's build/, "
                                  "else the user cache folder)")
    p.add_argument("--force", action="store_true", help="rebuild everything")
    p.add_argument("--controllers", choices=("native", "python"), default=None,
                   help="controller FMUs generated from the laws to C (native) or pythonfmu FMUs (python) "
                        "(default: native)")
    p.add_argument("--platforms", default=None, metavar="LIST",
                   help="binaries in the native FMUs, comma-separated: linux64, win64 (mingw-w64) "
                        "(default: every platform whose compiler is installed)")
    p.add_argument("--verbose", action="store_true",
                   help="print the build commands and their output (default: one line per FMU or archive built)")
    p.set_defaults(func=_cmd_build)

    p = _command(sub, "run", "co-simulate a formation from its SSP: results, summary, figures and report",
                 "quadfmi run ssp/arrowhead --parameter-set example2 --out results/example2")
    p.add_argument("ssp", help="an .ssp archive, an SSP source folder (packed with the built FMUs first) "
                        "or the name of a committed system (arrowhead, crossing, sixquad)")
    p.add_argument("--parameter-set", default=None, help="parameter set name (default: the first)")
    p.add_argument("--start-value", action="append", metavar="COMP.VAR=VALUE",
                   help="start value of a parameter, applied after the parameter set (repeatable; "
                        "default: none)")
    p.add_argument("--stop-time", type=float, default=None, help="stop time in s (default: the SSD's DefaultExperiment)")
    p.add_argument("--step", type=float, default=None, help="communication step in s (default: the SSD's)")
    p.add_argument("--out", default=None, help="results folder (default: results/<ssp>-<set>)")
    p.add_argument("--output-interval", type=float, default=None,
                   help="interval of the recorded rows in s, a multiple of the step "
                        f"(default: {defaults.RUN_OUTPUT_INTERVAL:g})")
    p.add_argument("--outputs", action="append", metavar="PATTERN",
                   help="record only the outputs matching this glob, e.g. '*_plant.x' (repeatable; "
                        "default: all; above 7700 outputs (100 quads, about 40 with the radio) what the views need: positions, attitudes, "
                        "supervisor activity, references; '*' for all)")
    p.add_argument("--results-format", choices=("csv", "npy"), default=None,
                   help="results.csv (fmpy's CSV) or results.npy (NumPy, for long or wide runs); "
                        "default csv, above 7700 outputs npy")
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    p.add_argument("--figures-for", action="append", metavar="QUAD",
                   help="draw this quad's controls figure although its supervisor never acted (repeatable; "
                        "default: those whose supervisor acted)")
    p.add_argument("--force", action="store_true",
                   help="run even past the step cap (1e8 steps) or the free disk space")
    p.add_argument("--no-report", action="store_true", help="skip report.html (the interactive report)")
    p.add_argument("--animate", action="store_true", help="also write flight.mp4 (see quadfmi animate)")
    p.add_argument("--threads", type=int, default=None,
                   help="threads stepping the components, each after those it reads fresh values "
                        f"from, at most one per component (default: {defaults.THREADS}); results are the "
                        "same to the bit")
    p.add_argument("--algorithm", choices=("gauss-seidel", "jacobi"), default=None,
                   help="coupling algorithm: gauss-seidel (default: fresh outputs of the components "
                        "stepped before) or jacobi (every input as of the step's start, as libcosim; the "
                        "default with another --engine)")
    p.add_argument("--scenario", default=None, metavar="FILE",
                   help="variable actions at times, a libcosim scenario file (JSON or YAML; default: none)")
    p.add_argument("--engine", default=None, metavar="NAME",
                   help="the engine: master (default), libcosim, ecos or fmpy (simulate_ssp); the others "
                        "step Jacobi and need the engines extra, libcosim plays --scenario too (docs/interop.md)")
    p.set_defaults(func=_cmd_run)

    p = _command(sub, "compare", "deviations between two results folders of quadfmi run, their closest "
                 "pairs, supervisors and formation errors; exit 1 over the tolerance",
                 "quadfmi compare results/master results/libcosim --tolerance 1e-9")
    p.add_argument("results_a", help="a results folder of quadfmi run (or its results.csv / results.npy)")
    p.add_argument("results_b", help="the other results folder")
    p.add_argument("--tolerance", type=float, default=1e-6,
                   help="absolute deviation allowed, in each variable's unit (default: 1e-6)")
    p.add_argument("--figure", default="deviation.png", help="the deviation figure (default: deviation.png)")
    p.add_argument("--no-figure", action="store_true", help="draw no figure")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="also write the comparison into DIR: compare.json, the figure and report.html "
                        "(default: none)")
    p.set_defaults(func=_cmd_compare)

    p = _command(sub, "animate", "a results folder of quadfmi run as a video: MP4 or GIF",
                 "quadfmi animate results/example2 --out results/example2/flight.gif --view 3d")
    p.add_argument("results_dir", help="a results folder of quadfmi run (results.csv or results.npy)")
    p.add_argument("--out", default=None, help="flight.mp4 or flight.gif (default: RESULTS_DIR/flight.mp4)")
    p.add_argument("--fps", type=float, default=20.0, help="frames per second (default: 20)")
    p.add_argument("--speed", type=float, default=1.0, help="simulated seconds per second of video (default: 1)")
    p.add_argument("--view", choices=("top", "3d"), default="top", help="seen from above (default) or in 3-D")
    p.add_argument("--dpi", type=int, default=100, help="the frame is 8 x 8 inches at this dpi (default: 100)")
    p.set_defaults(func=_cmd_animate)

    p = _command(sub, "formation", "write the SSP source folder of a generated formation",
                 "quadfmi formation --quads 12 --layout vee --out formations/vee12")
    p.add_argument("--quads", type=int, required=True, help="number of quads, the leader included")
    p.add_argument("--layout", choices=("grid", "vee", "ring", "disc"), default="grid",
                   help="slot layout (default: grid)")
    p.add_argument("--spacing", type=float, default=2.0, help="slot spacing in m (default: 2)")
    p.add_argument("--watch", type=int, default=2,
                   help="neighbours each follower's supervisor watches: its nearest earlier slots (default: 2)")
    p.add_argument("--start", choices=("mirrored", "slots"), default=None,
                   help="initial positions: slots reflected through the leader's, or on them (default: "
                   "mirrored, slots with --to)")
    p.add_argument("--path", choices=("circle", "line"), default="circle",
                   help="leader path: the paper's 10 m circle (default) or a straight line at 1 m/s along x")
    p.add_argument("--to", default=None, metavar="SHAPE",
                   help="a show: change to this shape in flight, a layout (grid, vee, ring, disc) or a file of "
                   "'xi, gamma' slot lines, centred on the first; slots paired by CAPT (docs/shows.md; default: "
                   "none, the formation keeps its shape)")
    p.add_argument("--transition-start", type=float, default=None,
                   help=f"with --to: when the slots start to move, in s (default: {defaults.TRANSITION_START:g})")
    p.add_argument("--transition-duration", type=float, default=None,
                   help=f"with --to: how long they take, in s (default: {defaults.TRANSITION_DURATION:g})")
    p.add_argument("--name", default=None, help="system name (default: <layout><quads>, with --to "
                   "<layout>-to-<shape><quads>; -radio appended with --radio)")
    p.add_argument("--radio", action="store_true",
                   help="a radio component between each quad and its supervisor's neighbour inputs, with "
                   "the sets example2-<link> for the links ideal, 20ms, 50ms-loss10, 100ms-burst30 (docs/radio.md)")
    p.add_argument("--out", required=True, help="the SSP source folder to write: missing, empty or one "
                   "this command wrote (never a folder holding anything else)")
    p.set_defaults(func=_cmd_formation)

    p = _command(sub, "stability", "stability analysis of the error dynamics (13), of the paper's gains or "
                 "of an SSP's", "quadfmi stability ssp/arrowhead --parameter-set example2 --json -")
    p.add_argument("ssp", nargs="?", default=None, help="SSP to read the parameters from (default: the paper's gains)")
    p.add_argument("--parameter-set", default=None,
                   help="parameter set name (default: the first that gives the first controller's values)")
    p.add_argument("--json", default=None, metavar="FILE",
                   help="write the analysis as JSON to this file ('-': to stdout, the report then on stderr; "
                        "default: no JSON)")
    p.add_argument("--out", default=None, help="folder for the figures (default: results/stability-paper, or "
                   "results/stability-<ssp>-<set>)")
    p.add_argument("--latency", default=None, metavar="L[,L...]",
                   help="instead: the delay margins of eq. (25) and the barrier filter with the neighbour's "
                        "information L communication steps old (docs/stability.md; default: not analysed)")
    p.set_defaults(func=_cmd_stability)

    p = _command(sub, "sweep", "parameter sweep or Monte Carlo study on Dask (docs/sweeps.md)",
                 "quadfmi sweep ssp/arrowhead --parameter-set example2 --vary follower2_supervisor.d_star=1:3:5")
    p.add_argument("ssp", help="an .ssp archive, an SSP source folder (packed with the built FMUs first) "
                        "or the name of a committed system (arrowhead, crossing, sixquad)")
    p.add_argument("--parameter-set", default=None, help="parameter set every run starts from (default: the first)")
    p.add_argument("--vary", action="append", default=[], metavar="COMP.VAR=START:STOP:NUM|V1,V2,...",
                   help="a grid axis (repeatable: the runs cover the full grid; default: none)")
    p.add_argument("--sample", action="append", default=[], metavar="COMP.VAR=uniform:A:B|normal:MU:SIGMA",
                   help="a sampled variable (repeatable), drawn --samples times (default: none)")
    p.add_argument("--samples", type=int, default=None,
                   help="number of draws of the --sample variables (default: none; needed with --sample)")
    p.add_argument("--seed", type=int, default=0, help="seed of the draws (default: 0)")
    p.add_argument("--stop-time", type=float, default=None, help="stop time in s (default: the SSD's)")
    p.add_argument("--step", type=float, default=None, help="communication step in s (default: the SSD's)")
    p.add_argument("--out", default=None, help="output folder (default: results/sweep-<ssp>-<set>); "
                   "rerun with the same folder to resume")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="an existing Dask scheduler (tcp://host:port) (default: a local cluster)")
    p.add_argument("--workers", type=int, default=None, help="worker processes of the local cluster (default: one per core)")
    p.add_argument("--threads", type=int, default=None,
                   help=f"threads of each run (default: {defaults.THREADS}, the workers occupy the cores)")
    p.add_argument("--collision-distance", type=float, default=0.1,
                   help="a pair closer than this (m) has collided (default: 0.1)")
    p.add_argument("--metric", default="min_distance", help="the sweep.csv column the figure shows "
                   "(default: min_distance)")
    p.set_defaults(func=_cmd_sweep)

    p = _command(sub, "container", "one FMU of a whole formation (or of one quad) with fmucontainer "
                 "(docs/interop.md)", "quadfmi container ssp/arrowhead --parameter-set example2 --out arrowhead.fmu")
    p.add_argument("ssp", help="an .ssp archive, an SSP source folder (packed with the built FMUs first) "
                        "or the name of a committed system (arrowhead, crossing, sixquad)")
    p.add_argument("--parameter-set", default=None,
                   help="the set whose values become the start values (default: the first)")
    p.add_argument("--fmi", type=int, choices=(2, 3), default=2, help="the container's FMI version (default: 2)")
    p.add_argument("--quad", default=None, help="only this quad's components, e.g. follower2 (default: every quad)")
    p.add_argument("--out", default=None, help="the FMU to write, any name ending in .fmu "
                   "(default: <system>[_<quad>]_<set>.fmu)")
    p.add_argument("--schedule", choices=("sequential", "parallel"), default="sequential",
                   help="sequential: Gauss-Seidel in the master's order (default); parallel: the "
                        "container's Jacobi mode")
    p.set_defaults(func=_cmd_container)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one command; return its exit status (see the module docstring). Warnings (such as the
    master's note of an algebraic loop it cuts) are printed as one line each, naming the command.
    SIGTERM and SIGHUP end the command as Ctrl-C does (:class:`quadfmi.interrupts.Interrupted`):
    its clean-up runs, and the status is 128 + the signal's number."""
    args = make_parser().parse_args(argv)

    def one_line(message, category, filename, lineno, file=None, line=None):
        print(f"quadfmi {args.command}: warning: {message}", file=sys.stderr)

    with Interrupted() as interrupted, warnings.catch_warnings():
        warnings.showwarning = one_line
        try:
            status = args.func(args)
            sys.stdout.flush()      # here, where a reader gone away is seen, not at the interpreter's exit
            return status
        except UserError as exc:
            print(f"quadfmi {args.command}: error: {exc}", file=sys.stderr)
            return 2
        except SimulationError as exc:
            if interrupted.signum is not None:
                return _interrupted(interrupted)
            print(f"\nquadfmi {args.command}: simulation failed: {exc}", file=sys.stderr)
            return 1
        except KeyboardInterrupt:
            return _interrupted(interrupted)
        except BrokenPipeError:
            return _reader_gone()


def _reader_gone() -> int:
    """The reader of standard output went away (``quadfmi ... | head``): nothing more is written
    there (Python's own flush at exit included), and the status is a shell's for SIGPIPE."""
    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return 128 + signal.SIGPIPE


def _interrupted(interrupted: Interrupted) -> int:
    what = "interrupted" if interrupted.exit_status == 128 + signal.SIGINT else f"terminated ({interrupted.name})"
    print(f"\nquadfmi: {what}", file=sys.stderr)
    return interrupted.exit_status


def console_main() -> None:
    """The ``quadfmi`` program: :func:`main`, then exit with its status. SIGINT, SIGTERM and
    SIGHUP are held from then on, so a signal after the work is done (during the interpreter's
    shutdown) no longer changes the status nor kills the process by the signal. The process ends
    with the command, which may leave the collector paused (:func:`quadfmi.garbage.paused_to_the_end`)."""
    process_ends_with_command()
    status = main()
    signal.pthread_sigmask(signal.SIG_BLOCK, set(INTERRUPTS))
    raise SystemExit(status)


if __name__ == "__main__":
    console_main()
