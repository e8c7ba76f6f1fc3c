"""The Monte Carlo safety study of docs/supervision.md: random starts of every quad of the
arrowhead and the crossing, under no supervision (example1), the paper's rule (example2) and the
barrier filter (cbf), on Dask through ``quadfmi.sweep`` (the library behind ``quadfmi sweep
--sample``).

The starts: every quad's initial x and y drawn independently and uniformly from its nominal
start ± r (arrowhead r = 1 m, crossing r = 0.25 m), z as nominal.  Each quad moves by at most
r √2, so every pair starts at least (nominal minimum - 2 √2 r) apart: 5 - 2.83 = 2.17 m in the
arrowhead, 2 - 0.71 = 1.29 m in the crossing, more than d_s = 1.2 m in both.  The same seed
gives the three methods the same starts (a paired comparison).

Per method: the rate of collisions (a pair closer than 0.1 m), of d_s violations (a pair closer
than d_s = 1.2 m) and of deadlocks (a quad, the leader included, more than 0.2 m from its slot at
the end), each with its 95 % Wilson score interval; the worst run of each kind with the
``quadfmi run`` command that repeats it.  Run from the repository after ``python -m quadfmi build``::

    PYTHONPATH=. python bench/monte_carlo.py --samples 1000 --out results/monte-carlo

(the full study: 6000 runs of 20 s; ``--systems`` and ``--sets`` run a part of it).  It writes one sweep folder per system and set (resumable:
the same command continues), ``table.md`` and ``monte_carlo.png``, and prints the table.

``--radio`` runs the study under the radio instead (:mod:`radio_cells`): the radio systems
``arrowhead-radio`` and ``crossing-radio``, the same starts, in every cell of latency {1 step, 20,
50, 100 ms} x loss {0, 10 % independent, 30 % in bursts of 10 packets}, for the paper's rule,
the barrier filter and the age-aware filter; ``--chunks`` chunks of ``--samples`` runs per cell
for the age-aware filter, one for the other two (the issue's 1000 and 200: ``--samples 200
--chunks 5``)::

    PYTHONPATH=. python bench/monte_carlo.py --radio --samples 200 --chunks 5 --out results/monte-carlo-radio
"""

from __future__ import annotations

import argparse
import math
import time
import warnings
from pathlib import Path

import numpy as np

from quadfmi.ssp.formations import ARROWHEAD, CROSSING

SYSTEMS = {"arrowhead": (ARROWHEAD, 1.0), "crossing": (CROSSING, 0.25)}
METHODS = {"example1": "no supervision", "example2": "the paper's rule", "cbf": "barrier filter"}
D_S = 1.2
COLLISION = 0.1
DEADLOCK = 0.2
KINDS = ("collision", "d_s violation", "deadlock")


def start_distribution(formation, radius: float) -> dict:
    """``--sample`` distributions: each quad's x0, y0 uniform on its nominal start ± ``radius``."""
    sample = {}
    for quad in formation.quads:
        for axis, value in zip("xy", quad.initial_position):
            sample[f"{quad.name}_plant.{axis}0"] = {"distribution": "uniform", "a": value - radius, "b": value + radius}
    return sample


def sweep_command(system: str, parameter_set: str, sample: dict, samples: int, seed: int, out: Path) -> str:
    """The ``quadfmi sweep`` command line of one sweep of the study."""
    options = " ".join(f"--sample {name}=uniform:{d['a']!r}:{d['b']!r}" for name, d in sample.items())
    return (f"quadfmi sweep build/ssp/{system}.ssp --parameter-set {parameter_set} {options} "
            f"--samples {samples} --seed {seed} --out {out}")


def wilson(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """The 95 % Wilson score interval of a rate ``k / n``."""
    if n == 0:
        return (math.nan, math.nan)
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def outcomes(table) -> dict:
    """Per kind, a boolean per run (ok runs only) and the run's severity (larger: worse)."""
    ok = table[table["status"] == "ok"]
    final = ok[[c for c in ok.columns if c.endswith(".final_error")]].max(axis=1)
    return {"ok": ok,
            "collision": (ok["min_distance"] < COLLISION, -ok["min_distance"]),
            "d_s violation": (ok["min_distance"] < D_S, -ok["min_distance"]),
            "deadlock": (final > DEADLOCK, final)}


def rerun_command(system: str, parameter_set: str, row, sample: dict) -> str:
    """The ``quadfmi run`` command that repeats one run of the study."""
    values = " ".join(f"--start-value {name}={float(row[name])!r}" for name in sample)
    return f"quadfmi run build/ssp/{system}.ssp --parameter-set {parameter_set} {values}"


def summarise(system: str, parameter_set: str, table, sample: dict) -> dict:
    """Counts, rates, Wilson intervals and the worst run of each kind."""
    result = outcomes(table)
    ok = result["ok"]
    n = len(ok)
    out = {"system": system, "set": parameter_set, "runs": len(table), "ok": n, "kinds": {}}
    for kind in KINDS:
        flags, severity = result[kind]
        k = int(flags.sum())
        worst = ok.loc[severity.idxmax()] if k else None
        out["kinds"][kind] = {"count": k, "rate": k / n if n else math.nan, "interval": wilson(k, n),
                              "worst": None if worst is None else {
                                  "run": int(worst["run"]), "min_distance": float(worst["min_distance"]),
                                  "final_error": float(result["deadlock"][1][worst.name]),
                                  "command": rerun_command(system, parameter_set, worst, sample)}}
    out["min_distance"] = ok["min_distance"].to_numpy()
    out["final_error"] = result["deadlock"][1].to_numpy()
    if system == "crossing" and parameter_set == "cbf":
        rms = ok[[c for c in ok.columns if c.endswith(".formation_error_rms")]].max(axis=1)
        good = (ok["min_distance"] >= 0.9 * D_S) & (rms < 0.3) & (result["deadlock"][1] <= DEADLOCK)
        out["crossing_goal"] = (int(good.sum()), n)
    return out


def kind_cells(result: dict) -> list[str]:
    """Each kind's count, rate and 95 % Wilson interval as table cells."""
    cells = []
    for kind in KINDS:
        k = result["kinds"][kind]
        lo, hi = k["interval"]
        cells.append(f"{k['count']} ({100 * k['rate']:.1f} %, 95 %: {100 * lo:.1f}-{100 * hi:.1f} %)")
    return cells


def markdown(results: list[dict]) -> str:
    """The study's table (one row per system and method)."""
    lines = ["| system | method | runs | collisions (< 0.1 m) | d_s violations (< 1.2 m) | "
             "deadlocks (a quad > 0.2 m off its slot at 20 s) |", "|---|---|---|---|---|---|"]
    for r in results:
        cells = kind_cells(r)
        runs = f"{r['ok']}" + (f" ({r['runs'] - r['ok']} failed)" if r["runs"] != r["ok"] else "")
        lines.append(f"| {r['system']} | {METHODS[r['set']]} (`{r['set']}`) | {runs} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def worst_runs(results: list[dict]) -> str:
    lines = []
    for r in results:
        for kind in KINDS:
            w = r["kinds"][kind]["worst"]
            if w is not None:
                lines.append(f"- {r['system']} `{r['set']}`, worst {kind} (run {w['run']}: closest pair "
                             f"{w['min_distance']:.3f} m, largest final slot error {w['final_error']:.3f} m):\n"
                             f"  `{w['command']}`")
    return "\n".join(lines)


def figure(results: list[dict], path: Path) -> None:
    """Per system: the three rates per method with their intervals, and the closest approach."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    systems = [system for system in SYSTEMS if any(r["system"] == system for r in results)]
    fig, axes = plt.subplots(2, len(systems), figsize=(6 * len(systems), 8), squeeze=False)
    for col, system in enumerate(systems):
        rows = [r for r in results if r["system"] == system]
        ax = axes[0, col]
        width = 0.8 / len(rows)
        for i, r in enumerate(rows):
            rates = [100 * r["kinds"][k]["rate"] for k in KINDS]
            lo = [100 * max(0.0, r["kinds"][k]["rate"] - r["kinds"][k]["interval"][0]) for k in KINDS]
            hi = [100 * max(0.0, r["kinds"][k]["interval"][1] - r["kinds"][k]["rate"]) for k in KINDS]
            ax.bar(np.arange(len(KINDS)) + i * width, rates, width, yerr=[lo, hi], capsize=3,
                   label=f"{METHODS[r['set']]} ({r['ok']} runs)")
        ax.set_xticks(np.arange(len(KINDS)) + width * (len(rows) - 1) / 2, KINDS)
        ax.set_ylabel("runs (%), 95 % Wilson interval")
        ax.set_title(f"{system}: random starts of every quad")
        ax.legend(fontsize=8)
        ax = axes[1, col]
        for r in rows:
            ax.hist(r["min_distance"], bins=40, histtype="step", label=METHODS[r["set"]])
        for value, text in ((COLLISION, "collision"), (D_S, "d_s")):
            ax.axvline(value, color="k", linestyle=":" if text == "d_s" else "--", linewidth=1)
        ax.set_xlabel("closest pair over 20 s (m); dashed: 0.1 m, dotted: d_s = 1.2 m")
        ax.set_ylabel("runs")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    from distributed import Client, LocalCluster

    from quadfmi.sweep import sweep

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=19)
    parser.add_argument("--stop-time", type=float, default=20.0,
                        help="each run's length in s (a deadlock: a quad off its slot at the end)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--build", type=Path, default=Path("build"))
    parser.add_argument("--out", type=Path, default=Path("results/monte-carlo"))
    parser.add_argument("--systems", nargs="+", choices=list(SYSTEMS), default=list(SYSTEMS))
    parser.add_argument("--sets", nargs="+", choices=list(METHODS), default=list(METHODS),
                        help="parameter sets (methods) to run (default: all three)")
    parser.add_argument("--radio", action="store_true", help="the study under the radio (bench/radio_cells.py)")
    parser.add_argument("--chunks", type=int, default=5,
                        help="--radio: chunks of --samples runs per cell for the age-aware filter")
    parser.add_argument("--figure", type=Path, default=None, help="--radio: also write the figure here")
    parser.add_argument("--until", default=None, help="--radio: start no chunk after this UTC time (HH:MM)")
    parser.add_argument("--methods", nargs="+", choices=("example2", "cbf", "agecbf"), default=None,
                        help="--radio: the methods to run (default: all three)")
    parser.add_argument("--cells", nargs="+", default=None,
                        help="--radio: the cells to run as LATENCY:LOSS, e.g. 100:0 100:30 (default: all twelve)")
    parser.add_argument("--supervisor", action="append", default=None, metavar="NAME=VALUE",
                        help="--radio: set this parameter on every supervisor (e.g. cbf_snap=50)")
    parser.add_argument("--report-only", action="store_true",
                        help="--radio: run nothing, write the table and figure of the chunks that finished")
    args = parser.parse_args()
    if args.radio:
        from radio_cells import radio_study
        radio_study(args)
        return
    results, started = [], time.perf_counter()
    with LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster, \
            Client(cluster) as client:
        for system in args.systems:
            sample = start_distribution(*SYSTEMS[system])
            for parameter_set in args.sets:
                out = args.out / f"{system}-{parameter_set}"
                print(sweep_command(system, parameter_set, sample, args.samples, args.seed, out), flush=True)
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    table = sweep(args.build / "ssp" / f"{system}.ssp", parameter_set=parameter_set, sample=sample,
                                  samples=args.samples, seed=args.seed, stop_time=args.stop_time, client=client,
                                  out_dir=out, collision_distance=COLLISION, progress=lambda done, total: None)
                results.append(summarise(system, parameter_set, table, sample))
                print(f"  {time.perf_counter() - started:.0f} s so far", flush=True)
    wall = time.perf_counter() - started
    text = markdown(results) + "\n\n" + worst_runs(results)
    for r in results:
        if "crossing_goal" in r:
            good, n = r["crossing_goal"]
            text += (f"\n\ncrossing `cbf`: every pair >= 0.9 d_s, every follower's formation error RMS "
                     f"(10-20 s) < 0.3 m and every quad within 0.2 m of its slot at 20 s in {good} of {n} runs")
    text += f"\n\n{len(results)} sweeps of {args.samples} runs, {args.workers} workers: {wall:.0f} s wall"
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "table.md").write_text(text + "\n")
    figure(results, args.out / "monte_carlo.png")
    print(text)


if __name__ == "__main__":
    main()
