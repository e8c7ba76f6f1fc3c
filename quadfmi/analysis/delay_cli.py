"""``quadfmi stability [SSP] --latency L[,L...]``: the delay margins of :mod:`.delay`.

Without ``SSP`` the paper's gains of eq. (23) (``k1 = 2.5``, ``k2 = 0.8``) and the barrier filter's
defaults (``k0 = 1``, ``k1 = 2``) at the committed systems' step of 1 ms; with ``SSP`` those of its
first ``*_supervisor`` component in the chosen parameter set (missing ones: the defaults), at
1 ms (every committed SSD's step).
"""

from __future__ import annotations

import json
from pathlib import Path

from quadfmi.analysis.delay import DEFAULT_STEP, PAPER_K1, PAPER_K2, delay_analysis, format_delay_report
from quadfmi.errors import UserError
from quadfmi.laws.barrier import BarrierParameters
from quadfmi.output import check_output_file, write_file_atomically


def supervisor_gains(ssp: str | None, parameter_set: str | None) -> tuple[float, float, BarrierParameters]:
    """``(k1, k2, barrier)`` of the paper, or of an SSP's first supervisor component.

    Parameters
    ----------
    ssp : str or None
        SSP folder or archive; ``None``: the paper's gains.
    parameter_set : str or None
        Parameter set (default: the first that holds the supervisor's values).

    Returns
    -------
    tuple
    """
    if ssp is None:
        if parameter_set is not None:
            raise UserError("--parameter-set needs an SSP to read it from")
        return PAPER_K1, PAPER_K2, BarrierParameters()
    from quadfmi.analysis.params import component_values, read_sets
    from quadfmi.ssp.reader import choose_parameter_set

    path = Path(ssp)
    if not path.exists():
        raise UserError(f"{ssp}: no such SSP folder or archive")
    ssd, sets = read_sets(path)
    names = [c.name for c in ssd.system.elements if c.name.endswith("_supervisor")]
    if not names:
        raise UserError(f"{ssp}: no component named *_supervisor")
    if parameter_set is None:
        bound = [n for n, values in sets.items() if any(k.startswith(f"{names[0]}.") for k in values)]
        parameter_set = bound[0] if bound else None
    values = {}
    if parameter_set is not None:
        choose_parameter_set(ssp, sets, parameter_set)
        values = component_values(sets[parameter_set], names[0])
    barrier = BarrierParameters()._replace(k0=values.get("cbf_k0", BarrierParameters().k0),
                                           k1=values.get("cbf_k1", BarrierParameters().k1))
    return values.get("k1", PAPER_K1), values.get("k2", PAPER_K2), barrier


def latency_cli(args) -> int:
    """``quadfmi stability --latency``: print the margins; exit 0 when every ``L`` is stable, else 1.

    Parameters
    ----------
    args : argparse.Namespace
        ``latency`` (whole communication steps, :func:`quadfmi.cli.parse_latencies`), ``ssp``,
        ``parameter_set``, ``json``.

    Returns
    -------
    int
    """
    latencies = args.latency
    ssp = getattr(args, "ssp", None)
    k1, k2, barrier = supervisor_gains(ssp, getattr(args, "parameter_set", None))
    if args.json and args.json != "-":
        check_output_file(args.json)
    result = delay_analysis(latencies, DEFAULT_STEP, k1, k2, barrier)
    report = format_delay_report(result)
    document = json.dumps({"source": ssp, "delay": result}, indent=1)
    if args.json == "-":
        import sys
        print(report, file=sys.stderr)
        print(document)
    else:
        print(report)
        if args.json:
            write_file_atomically(args.json, document)
            print(f"wrote {args.json}")
    return 0 if result["stable"] else 1
