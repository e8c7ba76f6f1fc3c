"""``quadfmi stability [SSP --parameter-set NAME] [--json FILE] [--out DIR]``.

Without ``SSP`` the paper's gains (section V) are analysed. With ``SSP`` (a source folder such as
``ssp/arrowhead`` or an ``.ssp`` archive) the gains of every ``*_controller`` component and the
constants of its ``*_plant`` in the chosen parameter set (default: the first) are analysed;
quads with identical parameters are analysed once. Prints poles, damping, the verdict and the
largest stable communication step; writes the figures into ``DIR`` (default
``results/stability-<ssp>-<set>`` or ``results/stability-paper``) and the whole analysis as JSON
when ``--json`` is given (``--json -``: to stdout, the report then on stderr). Exit status 0 when
every analysed loop is stable and meets the paper's conditions, 1 otherwise, 2 on bad input.
With ``--latency L[,L...]`` the delay margins of :mod:`.delay_cli` are printed instead.
"""

from __future__ import annotations

import contextlib
import json
import sys
from pathlib import Path
from typing import Any

from quadfmi.analysis.gains import PAPER_GAINS, PLANT_CONSTANTS, SCALAR_GAINS
from quadfmi.analysis.params import read_quad_parameters
from quadfmi.analysis.report import analyse, format_report, write_figures
from quadfmi.errors import UserError
from quadfmi.output import check_output_file, check_writable_folder, write_file_atomically

_KNOWN = set(SCALAR_GAINS) | set(PLANT_CONSTANTS) | {f"D{i}_{r}{c}" for i in (1, 2) for r in "123" for c in "123"}


def analysis_cases(ssp: str | None, parameter_set: str | None) -> list[dict[str, Any]]:
    """The gain sets to analyse: one per group of quads with identical parameters.

    Parameters
    ----------
    ssp : str or None
        SSP folder or archive; ``None`` for the paper's gains.
    parameter_set : str or None
        Parameter set name (default the first).

    Returns
    -------
    list of dict
        ``{"label", "quads", "parameter_set", "gains", "plant", "ignored"}`` per group.

    Raises
    ------
    quadfmi.errors.UserError
        Missing SSP, unknown parameter set, unusable values (an SSPError is one).
    """

    if ssp is None:
        if parameter_set is not None:
            raise UserError("--parameter-set needs an SSP to read it from")
        return [{"label": "paper's gains (section V)", "quads": [], "parameter_set": None,
                 "gains": dict(PAPER_GAINS), "plant": None, "ignored": []}]
    path = Path(ssp)
    if not path.exists():
        raise UserError(f"{ssp}: no such SSP folder or archive")
    quads = read_quad_parameters(path, parameter_set)
    cases: list[dict[str, Any]] = []
    for q in quads:
        gains = {n: v for n, v in q.controller.items() if n in _KNOWN}
        plant = {n: v for n, v in q.plant.items() if n in PLANT_CONSTANTS}
        for case in cases:
            if case["gains"] == gains and case["plant"] == plant:
                case["quads"].append(q.quad)
                break
        else:
            cases.append({"quads": [q.quad], "parameter_set": q.parameter_set, "gains": gains, "plant": plant,
                          "ignored": sorted(set(q.controller) - _KNOWN)})
    for case in cases:
        case["label"] = f"{path.name} [{case['parameter_set']}]: {', '.join(case['quads'])}"
    return cases


def stability_cli(args) -> int:
    """Entry point of ``quadfmi stability`` (see the module docstring).

    Parameters
    ----------
    args : argparse.Namespace
        ``ssp``, ``parameter_set``, ``json``, ``out`` and ``latency`` (given: the delay
        margins of :mod:`.delay_cli` instead).

    Returns
    -------
    int
        Exit status.
    """
    if getattr(args, "latency", None) is not None:
        from quadfmi.analysis.delay_cli import latency_cli

        return latency_cli(args)
    ssp = getattr(args, "ssp", None)
    cases = analysis_cases(ssp, getattr(args, "parameter_set", None))
    if args.out:
        out_dir = Path(args.out)
    elif ssp is None:
        out_dir = Path("results", "stability-paper")
    else:
        out_dir = Path("results", f"stability-{Path(ssp).stem}-{cases[0]['parameter_set']}")
    check_writable_folder(out_dir, "figures folder")  # before the analysis, not after it
    if args.json and args.json != "-":
        check_output_file(args.json)
    # with --json - the JSON is stdout's only content: the report goes to stderr
    with contextlib.redirect_stdout(sys.stderr) if args.json == "-" else contextlib.nullcontext():
        report = [_analyse_case(case, out_dir, prefix=f"{case['quads'][0]}_" if len(cases) > 1 else "")
                  for case in cases]
    document = json.dumps({"source": ssp, "cases": report}, indent=1)
    if args.json == "-":
        print(document)
    elif args.json:
        write_file_atomically(args.json, document)
        print(f"wrote {args.json}")
    return 0 if all(entry["analysis"]["stable"] for entry in report) else 1


def _analyse_case(case: dict, out_dir: Path, prefix: str) -> dict:
    """Analyse one gain set: print its report, write its figures; return its entry of the JSON."""
    try:
        result = analyse(case["gains"], case["plant"])
    except ValueError as exc:
        raise UserError(f"{case['label']}: {exc}") from None
    print(format_report(result, case["label"]))
    if case["ignored"]:
        print(f"(parameters not used by the analysis: {', '.join(case['ignored'])})")
    responses = None
    if result["stable"]:
        responses, why = _cosim_responses(case, result["sampled"]["largest_stable_step"])
        if responses is None:
            print(f"linear-vs-co-simulation figure skipped: {why}", file=sys.stderr)
        else:
            result["cosimulation"] = {k: responses[k] for k in ("step", "relative_deviation", "peak", "initial_state")}
            print(f"linear (13) vs co-simulated FMUs (h = {responses['step']:g} s): max deviation "
                  f"{100 * responses['relative_deviation']:.3f}% of the peak")
            for run in responses.get("step_runs", []):
                print(f"co-simulation at h = {run['step']:.4g} s (spectral radius {run['rho']:.3f}): {run['outcome']}")
            result["cosimulation"]["step_runs"] = [
                {k: run[k] for k in ("step", "rho", "outcome")} for run in responses.get("step_runs", [])]
    files = write_figures(result, out_dir, case["gains"], case["plant"], responses, prefix, label=case["label"])
    print("figures: " + ", ".join(str(f) for f in files))
    print()
    return {"label": case["label"], "quads": case["quads"], "parameter_set": case["parameter_set"],
            "analysis": result}


def _cosim_responses(case, h_star=None):
    """Linear-vs-co-simulation comparison with the built FMUs, or ``(None, reason)``.

    With ``h_star`` also two runs at ``0.97 h*`` and ``1.3 h*`` against the ZOH prediction.
    """
    try:
        from quadfmi.analysis.cosim import compare_linear_and_cosimulation, fmu_paths, step_runs
        fmus = fmu_paths()
        out = compare_linear_and_cosimulation(fmus, case["gains"], case["plant"])
        if h_star is not None and 0 < h_star < float("inf"):
            out["step_runs"] = step_runs(fmus, case["gains"], case["plant"], h_star)
        return out, ""
    except Exception as exc:  # FMUs not buildable here: the rest of the analysis stands
        return None, f"{type(exc).__name__}: {exc}"
