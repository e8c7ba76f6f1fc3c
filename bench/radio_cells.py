"""The Monte Carlo safety study under the radio (``bench/monte_carlo.py --radio``): random starts
of every quad of ``arrowhead-radio`` and ``crossing-radio`` in every cell of latency x loss, for
the paper's rule (``example2``), the barrier filter (``cbf``) and the age-aware filter
(``agecbf``), on Dask through ``quadfmi.sweep``.

A cell sets every radio component of the system (``<quad>_radio``) to its latency and channel
through single-valued grid axes of the sweep, over the method's ``-ideal`` set (latency 1 step,
no loss, no noise, no range), so each run is ``quadfmi run <system> --parameter-set
<method>-ideal --start-value <quad>_radio.latency=... ...``.  Each chunk is one sweep of
``--samples`` starts drawn with the seed ``--seed + chunk`` (the starts of ``bench/monte_carlo.py``):
the age-aware filter runs ``--chunks`` chunks per cell, the other two methods the first, so
every method runs chunk 0's starts (a paired comparison there).  Every sweep folder is resumable:
the same command continues where it stopped; the table and the figure are made of what ran.
"""

from __future__ import annotations

import time
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from monte_carlo import COLLISION, KINDS, SYSTEMS, kind_cells, outcomes, start_distribution, wilson
from quadfmi.ssp.formations import RADIO_LINKS, with_radio

#: latency in steps of 1 ms (1 step, 20, 50, 100 ms)
LATENCIES = (1, 20, 50, 100)
_CHANNEL = ("p_good_bad", "p_bad_good", "loss_good", "loss_bad")
#: loss name -> the Gilbert-Elliott channel, the committed links' (quadfmi.ssp.formations.RADIO_LINKS)
LOSSES = {loss: {name: getattr(link, name) for name in _CHANNEL}
          for loss, link in zip(("0", "10 %", "30 % bursty"), (RADIO_LINKS[0], RADIO_LINKS[2], RADIO_LINKS[3]))}
RADIO_METHODS = {"example2": "the paper's rule", "cbf": "barrier filter", "agecbf": "age-aware filter"}
CELLS = [(latency, loss) for latency in LATENCIES for loss in LOSSES]


def cell_label(latency: int, loss: str) -> str:
    return f"{'1 step' if latency == 1 else f'{latency} ms'}, loss {loss}"


def overrides(args) -> list[tuple[str, float]]:
    """``--supervisor NAME=VALUE``: a parameter set on every supervisor of the system."""
    return [(name, float(value)) for name, value in (text.split("=", 1) for text in args.supervisor or ())]


def cell_grid(system: str, latency: int, loss: str, supervisor=()) -> dict:
    """The sweep's single-valued grid axes that put every radio of ``system`` in the cell (and
    every supervisor's parameters of ``supervisor``, ``(name, value)`` pairs)."""
    formation = with_radio(SYSTEMS[system][0])
    radios = [f"{quad.name}_radio" for quad in formation.quads if quad.neighbours]
    values = {"latency": latency, **LOSSES[loss]}
    grid = {f"{radio}.{name}": [value] for radio in radios for name, value in values.items()}
    grid.update({f"{quad.name}_supervisor.{name}": [value] for quad in formation.quads for name, value in supervisor})
    return grid


def chunk_folder(args, system: str, method: str, latency: int, loss: str, chunk: int) -> Path:
    changed = "".join(f"-{name}{value:g}" for name, value in overrides(args))
    changed += f"-{args.stop_time:g}s" if args.stop_time != 20.0 else ""
    return args.out / f"{system}-{method}-L{latency}-{loss.split()[0]}{changed}-{chunk}"


def cell_runs(client, args, system: str, method: str, latency: int, loss: str, chunk: int):
    """One chunk of one cell: the sweep's table (resumed if its folder holds one)."""
    from quadfmi.sweep import sweep

    sample = start_distribution(*SYSTEMS[system])
    out = chunk_folder(args, system, method, latency, loss, chunk)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return sweep(args.build / "ssp" / f"{system}-radio.ssp", parameter_set=f"{method}-ideal",
                     vary=cell_grid(system, latency, loss, overrides(args)), sample=sample, samples=args.samples,
                     seed=args.seed + chunk, stop_time=args.stop_time, client=client, out_dir=out,
                     collision_distance=COLLISION, figure=False, progress=lambda done, total: None)


def cell_summary(system: str, method: str, latency: int, loss: str, tables: list) -> dict:
    """Counts, Wilson intervals and the closest pair of one cell over its chunks."""
    table = pd.concat(tables, ignore_index=True)
    result = outcomes(table)
    n = len(result["ok"])
    kinds = {}
    for kind in KINDS:
        k = int(result[kind][0].sum())
        kinds[kind] = {"count": k, "rate": k / n if n else float("nan"), "interval": wilson(k, n)}
    return {"system": system, "method": method, "latency": latency, "loss": loss, "runs": len(table), "ok": n,
            "kinds": kinds, "closest": float(result["ok"]["min_distance"].min()) if n else float("nan"),
            "worst_final": float(result["deadlock"][1].max()) if n else float("nan")}


def plan(args) -> list[tuple]:
    """The chunks in the order they run: every method's first chunk in every cell, then the
    age-aware filter's others (so a study cut short has every cell of every method);
    ``--methods``, ``--cells`` (``LATENCY:LOSS``, e.g. ``100:30``) choose a part."""
    methods = args.methods or list(RADIO_METHODS)
    cells = [(latency, loss) for latency, loss in CELLS if not args.cells or f"{latency}:{loss.split()[0]}" in args.cells]
    order = [(system, method, latency, loss, 0) for system in args.systems for method in methods
             for latency, loss in cells]
    order += [(system, "agecbf", latency, loss, chunk) for chunk in range(1, args.chunks * ("agecbf" in methods))
              for system in args.systems for latency, loss in cells]
    return order


def markdown(results: list[dict], stop_time: float = 20.0) -> str:
    """One row per system, method and cell: runs, and each kind's count with its interval."""
    lines = ["| system | method | cell | runs | collisions (< 0.1 m) | d_s violations (< 1.2 m) | "
             f"deadlocks (> 0.2 m off the slot at {stop_time:g} s) | closest pair (m) |", "|---|---|---|---|---|---|---|---|"]
    for r in results:
        lines.append(f"| {r['system']} | {RADIO_METHODS[r['method']]} | {cell_label(r['latency'], r['loss'])} | "
                     f"{r['ok']} | " + " | ".join(kind_cells(r)) + f" | {r['closest']:.3f} |")
    return "\n".join(lines)


def _counts(r: dict) -> str:
    """``collisions / d_s violations / deadlocks`` of one cell, a nonzero count with its interval."""
    parts = []
    for kind in KINDS:
        k = r["kinds"][kind]
        lo, hi = k["interval"]
        parts.append(f"{k['count']} ({100 * lo:.0f}-{100 * hi:.0f} %)" if k["count"] else "0")
    return " / ".join(parts)


def compact(results: list[dict]) -> str:
    """docs/supervision.md's table: one row per cell, per system and method its three counts."""
    columns = [(system, method) for system in dict.fromkeys(r["system"] for r in results) for method in RADIO_METHODS]
    rows = {(r["system"], r["method"], r["latency"], r["loss"]): r for r in results}
    runs = {c: sorted({r["ok"] for r in results if (r["system"], r["method"]) == c}) for c in columns}
    head = " | ".join(f"{system} {RADIO_METHODS[method]} ({'/'.join(map(str, runs[(system, method)]))} runs)"
                      for system, method in columns)
    lines = [f"| cell | {head} |", "|---" * (len(columns) + 1) + "|"]
    for latency, loss in CELLS:
        cells = [_counts(rows[(*c, latency, loss)]) if (*c, latency, loss) in rows else "-" for c in columns]
        lines.append(f"| {cell_label(latency, loss)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def verdicts(results: list[dict]) -> str:
    """Per system and method: the cells at 0 collisions (the largest latency per loss) and the
    first cell, in order of latency then loss, with a collision and with a d_s violation."""
    lines = []
    for system in dict.fromkeys(r["system"] for r in results):
        for method in RADIO_METHODS:
            rows = [r for r in results if r["system"] == system and r["method"] == method]
            if not rows:
                continue
            safe = []
            for loss in LOSSES:
                clean = [r["latency"] for r in rows if r["loss"] == loss]
                if not clean:
                    continue
                bad = [r["latency"] for r in rows if r["loss"] == loss and r["kinds"]["collision"]["count"]]
                ok = [latency for latency in clean if not bad or latency < min(bad)]
                safe.append(f"loss {loss}: {'none' if not ok else cell_label(max(ok), loss).split(',')[0]}")
            first = {kind: next((cell_label(r["latency"], r["loss"]) for r in rows if r["kinds"][kind]["count"]), "none")
                     for kind in ("collision", "d_s violation")}
            lines.append(f"- {system}, {RADIO_METHODS[method]}: 0 collisions up to {'; '.join(safe)}; first "
                         f"collision: {first['collision']}; first d_s violation: {first['d_s violation']}")
    return "\n".join(lines)


def figure(results: list[dict], path: Path) -> None:
    """Per system (rows) and kind (columns): the rate per cell and method with its interval."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    systems = list(dict.fromkeys(r["system"] for r in results))
    fig, axes = plt.subplots(len(systems), len(KINDS), figsize=(16, 4.2 * len(systems)), squeeze=False)
    x = np.arange(len(CELLS))
    for row, system in enumerate(systems):
        for col, kind in enumerate(KINDS):
            ax = axes[row, col]
            for i, method in enumerate(RADIO_METHODS):
                rows = {(r["latency"], r["loss"]): r for r in results if r["system"] == system and r["method"] == method}
                cells = [c for c in CELLS if c in rows]
                if not cells:
                    continue
                at = np.array([CELLS.index(c) for c in cells]) + (i - 1) * 0.22
                rate = np.array([100 * rows[c]["kinds"][kind]["rate"] for c in cells])
                lo = np.array([100 * rows[c]["kinds"][kind]["interval"][0] for c in cells])
                hi = np.array([100 * rows[c]["kinds"][kind]["interval"][1] for c in cells])
                runs = sorted({rows[c]["ok"] for c in cells})
                ax.errorbar(at, rate, yerr=np.clip([rate - lo, hi - rate], 0.0, None), fmt="o", capsize=3,
                            label=f"{RADIO_METHODS[method]} ({'/'.join(map(str, runs))} runs per cell)")
            ax.set_xticks(x, [cell_label(*c).replace(", loss ", "\n") for c in CELLS], fontsize=7)
            ax.set_ylabel(f"{kind}s (% of runs), 95 % Wilson")
            ax.set_title(f"{system} under the radio: {kind}s")
            ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def finished_chunks(args) -> dict:
    """``--report-only``: the tables of the chunks of :func:`plan` whose sweeps ran to the end."""
    from quadfmi.sweep import read_sweep

    tables: dict = {}
    for system, method, latency, loss, chunk in plan(args):
        folder = chunk_folder(args, system, method, latency, loss, chunk)
        if (folder / "sweep.csv").exists() and len(table := read_sweep(folder)) == args.samples:
            tables.setdefault((system, method, latency, loss), []).append(table)
    return tables


def run_chunks(args, tables: dict, started: float) -> None:
    """Run the chunks of :func:`plan` in order into ``tables`` (none started after ``--until``)."""
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster, \
            Client(cluster) as client:
        for system, method, latency, loss, chunk in plan(args):
            if args.until and time.strftime("%H:%M", time.gmtime()) >= args.until:
                print(f"stopped at {args.until} UTC before {system} {method} {cell_label(latency, loss)} chunk {chunk}")
                break
            table = cell_runs(client, args, system, method, latency, loss, chunk)
            tables.setdefault((system, method, latency, loss), []).append(table)
            print(f"{system} {method} {cell_label(latency, loss)} chunk {chunk}: {len(table)} runs, "
                  f"{time.perf_counter() - started:.0f} s so far", flush=True)


def radio_study(args) -> None:
    """Run the chunks of :func:`plan` in order (``--report-only``: none, the finished ones read
    back), then write ``table.md`` and the figure."""
    started = time.perf_counter()
    tables: dict = {}
    if args.report_only:
        tables = finished_chunks(args)
    else:
        run_chunks(args, tables, started)
    results = [cell_summary(*key, chunks) for key, chunks in tables.items()]
    if not results:
        raise SystemExit(f"{args.out}: no finished chunk")
    order = {(s, m, c): k for k, (s, m, c) in enumerate((s, m, c) for s in SYSTEMS for m in RADIO_METHODS for c in CELLS)}
    results.sort(key=lambda r: order[(r["system"], r["method"], (r["latency"], r["loss"]))])
    text = (markdown(results, args.stop_time) + "\n\n" + compact(results) + "\n\n" + verdicts(results) +
            f"\n\n{sum(r['runs'] for r in results)} runs")
    if not args.report_only:
        text += f", {args.workers} workers: {time.perf_counter() - started:.0f} s wall"
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "table.md").write_text(text + "\n")
    figure(results, args.out / "monte_carlo_radio.png")
    if args.figure:
        figure(results, args.figure)
    print(text)
