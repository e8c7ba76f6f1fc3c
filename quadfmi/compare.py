"""``quadfmi compare RESULTS_A RESULTS_B``: how far two runs of ``quadfmi run`` are apart.

For every variable both results files record: its largest absolute deviation over the
communication points both hold (matched to the nanosecond), its largest relative deviation (the
absolute one over the variable's largest magnitude in either run) and the first time the
absolute deviation exceeds the tolerance. Beside them, from each folder's ``summary.json``: the
closest pairs, the supervisors' active intervals and the formation errors of both runs. A figure
(``deviation.png`` by default) draws, against time, each quad's position deviation and the largest
deviation of any variable. Over the tolerance, the exit status is 1.

With ``--out DIR`` the comparison is also a folder of its own: ``compare.json`` (the deviation
table, the runs beside it and the deviation against time at up to
:data:`quadfmi.views.report.REPORT_SAMPLES` points), ``deviation.png`` and ``report.html``, whose
comparison section (:func:`quadfmi.views.report.comparison_html`) shows the table and the figure.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from quadfmi.errors import UserError
from quadfmi.master.results import read_results
from quadfmi.output import results_folder

#: Variables listed on stdout (the most deviating first; the rest are counted).
LISTED = 12
#: Pairs listed per run (the closest).
PAIRS = 3


def load_run(path: Path | str) -> tuple[np.ndarray, dict, Path]:
    """The results and the summary of a results folder (or of the results file in one)."""
    path = Path(path)
    folder = path if path.is_dir() else path.parent
    files = [path] if path.is_file() else [folder / name for name in ("results.npy", "results.csv")
                                            if (folder / name).is_file()]
    if not files or not (folder / "summary.json").is_file():
        raise UserError(f"{path}: not a results folder of quadfmi run (needs results.csv or results.npy "
                        "and summary.json)")
    try:
        summary = json.loads((folder / "summary.json").read_text())
        rows = read_results(files[0])
    except (ValueError, OSError) as exc:
        raise UserError(f"{files[0]}: unreadable ({exc})") from None
    return rows, summary, files[0]


def deviations(a: np.ndarray, b: np.ndarray, tolerance: float) -> tuple[np.ndarray, list[dict], dict]:
    """The common times and, per common variable, ``{"variable", "max_abs", "max_rel", "t_max",
    "first_over"}`` (most deviating first), and the absolute deviations by variable."""
    ka, kb = (np.rint(np.asarray(r["time"], dtype=np.float64) * 1e9).astype(np.int64) for r in (a, b))
    common, i, j = np.intersect1d(ka, kb, return_indices=True)
    names = [n for n in a.dtype.names[1:] if n in b.dtype.names]
    if len(common) == 0 or not names:
        raise UserError("the two results share no " + ("communication point" if len(common) == 0 else "variable"))
    t = common * 1e-9
    rows, gaps = [], {}
    for name in names:
        va, vb = (np.asarray(r[name], dtype=np.float64)[idx] for r, idx in ((a, i), (b, j)))
        with np.errstate(invalid="ignore"):
            gap = np.abs(va - vb)
        gap[np.isnan(gap)] = np.inf                   # one NaN, or infinities of one sign
        gap[(np.isnan(va) & np.isnan(vb)) | (va == vb)] = 0.0
        finite = np.abs(np.concatenate([va, vb]))
        finite = finite[np.isfinite(finite)]
        scale = float(finite.max()) if len(finite) else 0.0
        over = np.flatnonzero(gap > tolerance)
        k = int(np.argmax(gap))
        rows.append({"variable": name, "max_abs": float(gap[k]), "t_max": float(t[k]),
                     "max_rel": float(gap[k] / scale) if scale > 0 else 0.0,
                     "first_over": float(t[over[0]]) if len(over) else None})
        gaps[name] = gap
    rows.sort(key=lambda r: -r["max_abs"])
    return t, rows, gaps


#: the deviation curves' label for the largest deviation of any variable
ANY_VARIABLE = "any variable"


def deviation_curves(gaps: dict) -> dict[str, np.ndarray]:
    """Against time: each quad's position deviation (``"<quad> position (m)"``) and the largest
    deviation of any variable (:data:`ANY_VARIABLE`), each at least the smallest positive double
    (a logarithmic axis shows a zero there)."""
    tiny = np.finfo(float).tiny
    quads = [name[: -len("_plant.x")] for name in gaps if name.endswith("_plant.x")]
    curves = {f"{quad} position (m)": np.sqrt(sum(gaps[f"{quad}_plant.{axis}"] ** 2 for axis in "xyz"
                                                  if f"{quad}_plant.{axis}" in gaps)) for quad in quads}
    curves[ANY_VARIABLE] = np.max(np.vstack(list(gaps.values())), axis=0)
    return {label: np.maximum(values, tiny) for label, values in curves.items()}


def draw(path: Path, t: np.ndarray, gaps: dict, tolerance: float, labels: tuple[str, str]) -> None:
    """The figure: each quad's position deviation and the largest of any variable, against time."""
    from quadfmi.views import plots   # noqa: F401  (matplotlib set up without a screen)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5), layout="constrained")
    for label, values in deviation_curves(gaps).items():
        ax.semilogy(t, values, "k:" if label == ANY_VARIABLE else "-", label=label)
    ax.axhline(tolerance, color="r", lw=0.8, label=f"tolerance {tolerance:g}")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("|A - B|")
    ax.set_title(f"deviation of {labels[1]} from {labels[0]}")
    ax.legend(fontsize="small")
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _beside(summary: dict, label: str) -> list[str]:
    """The closest pairs, the supervisors that acted and the formation errors of one run."""
    lines = [f"  {label} ({summary.get('engine', 'master')}, {summary.get('algorithm', '?')}):"]
    for p in sorted(summary.get("pairs", []), key=lambda p: p["min_distance"])[:PAIRS]:
        lines.append(f"    d({p['a']}, {p['b']}) min {p['min_distance']:.6f} m at t = {p['t_min']:.3f} s"
                     + ("  COLLISION" if p.get("collision") else ""))
    for s in summary.get("supervisors", []):
        if s["activations"]:
            spans = ", ".join(f"[{on:.3f}, {off:.3f}]" for on, off in s["activations"])
            lines.append(f"    {s['quad']} supervisor active {spans} s")
    for e in summary.get("formation_error_rms", []):
        lines.append(f"    {e['quad']} formation error RMS {e['rms']:.6f} m")
    return lines


def compare(a: Path | str, b: Path | str, tolerance: float = 1e-6, figure: Path | str | None = "deviation.png",
            out: Path | str | None = None) -> dict:
    """Compare two results folders of ``quadfmi run``.

    Parameters
    ----------
    a, b : path
        Results folders (or the results files in them).
    tolerance : float
        The absolute deviation allowed (in each variable's own unit).
    figure : path, optional
        Where the deviation figure goes (None: no figure; with ``out``, its name in ``out``).
    out : path, optional
        A folder for the comparison (:func:`write_comparison`); not a results folder of a run.

    Returns
    -------
    dict
        ``{"variables": [...], "over": [names], "tolerance", "points", "text"}``; ``text`` is
        what ``quadfmi compare`` prints.
    """
    if not (tolerance >= 0.0 and np.isfinite(tolerance)):
        raise UserError(f"--tolerance {tolerance}: a finite number >= 0")
    if out is not None and (Path(out) / "summary.json").is_file():
        raise UserError(f"--out {out}: a results folder of quadfmi run; the comparison needs a folder of its own")
    (ra, sa, fa), (rb, sb, fb) = load_run(a), load_run(b)
    t, rows, gaps = deviations(ra, rb, tolerance)
    over = [r["variable"] for r in rows if r["first_over"] is not None]
    lines = [f"A = {fa}", f"B = {fb}",
             f"{len(rows)} common variables at {len(t)} common points ({t[0]:g} to {t[-1]:g} s); "
             f"tolerance {tolerance:g}: {len(over)} over"]
    for r in rows[:LISTED]:
        first = f"over from t = {r['first_over']:.6g} s" if r["first_over"] is not None else "within"
        lines.append(f"  {r['variable']:32s} max |A-B| {r['max_abs']:.3e} (t = {r['t_max']:.3f} s), "
                     f"relative {r['max_rel']:.3e}, {first}")
    if len(rows) > LISTED:
        lines.append(f"  ... {len(rows) - LISTED} more, each at most {rows[LISTED]['max_abs']:.3e}")
    beside = _beside(sa, "A") + _beside(sb, "B")
    lines += beside
    comparison = {"a": str(fa), "b": str(fb), "variables": rows, "over": over, "tolerance": tolerance,
                  "points": len(t), "beside": [line.strip() for line in beside]}
    if out is not None:
        write_comparison(out, comparison, t, gaps, None if figure is None else Path(figure).name)
        lines.append(f"  comparison {out} (compare.json, report.html)")
    elif figure is not None:
        draw(Path(figure), t, gaps, tolerance, (str(a), str(b)))
        lines.append(f"  figure {figure}")
    lines.append("OVER TOLERANCE" if over else "within tolerance")
    return {**comparison, "text": "\n".join(lines)}


def write_comparison(out: Path | str, comparison: dict, t: np.ndarray, gaps: dict, figure: str | None) -> Path:
    """The comparison's folder, written whole: ``compare.json`` (``comparison`` and, under
    ``curves``, :func:`deviation_curves` at up to :data:`quadfmi.views.report.REPORT_SAMPLES` of the
    common points), the figure ``figure`` (None: none) and ``report.html``."""
    from quadfmi.views.report import REPORT_SAMPLES, write_comparison_report

    kept = np.unique(np.linspace(0, len(t) - 1, min(REPORT_SAMPLES, len(t))).round().astype(int))
    curves = {"time": t[kept].tolist(), **{label: values[kept].tolist()
                                            for label, values in deviation_curves(gaps).items()}}
    with results_folder(out, marker="compare.json", writer="quadfmi compare") as staging:
        (staging / "compare.json").write_text(json.dumps({**comparison, "figure": figure, "curves": curves},
                                                         indent=1) + "\n")
        if figure is not None:
            draw(staging / figure, t, gaps, comparison["tolerance"], (comparison["a"], comparison["b"]))
        write_comparison_report(staging)
    return Path(out)


def compare_cli(args) -> int:
    """Entry point of ``quadfmi compare``: print the comparison; 1 when over tolerance."""
    report = compare(args.results_a, args.results_b, args.tolerance, None if args.no_figure else args.figure,
                     out=args.out)
    print(report["text"])
    return 1 if report["over"] else 0
