"""A show's figure: the closest distance between any two quads against time (docs/shows.md).

Self-contained (matplotlib and the recorded rows only): the closest pair of the quads flown with
their supervisors and without, and of the references they track (the planned paths, as the
reference FMUs computed them), with CAPT's bound, ``d*`` and the transition's window.  Each row's
closest pair is found by a k-d tree (``O(n log n)`` a row), so a thousand quads take seconds.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def closest_distance(result: np.ndarray, suffix: str = "_plant.", axes=("x", "y", "z"), every: int = 1) -> tuple:
    """``(time, distance)``: each ``every``-th row's smallest distance between two quads, from
    the columns ``<quad><suffix><axis>`` (the plants' positions by default; ``"_reference."``
    with ``("x_ref", "y_ref", "z_ref")`` the references')."""
    from scipy.spatial import cKDTree

    last = suffix + axes[0]
    quads = [name[: -len(last)] for name in result.dtype.names if name.endswith(last)]
    rows = result[::every]
    xyz = np.stack([np.column_stack([rows[f"{q}{suffix}{a}"] for a in axes]) for q in quads], axis=1)
    distance = np.array([cKDTree(points).query(points, k=2)[0][:, 1].min() for points in xyz])
    return np.asarray(rows["time"], dtype=float), distance


def show_closest_figure(runs: dict, *, d_star: float, bound: float | None = None, transition=None,
                        system: str | None = None, every: int = 1) -> plt.Figure:
    """The closest pair against time for each run, and the planned one.

    Parameters
    ----------
    runs : dict
        Label -> recorded rows (plant and reference positions); the first run's references are
        drawn as the planned paths.
    d_star : float
        The supervisors' activation distance (m), drawn as a line.
    bound : float, optional
        CAPT's separation bound of the planned paths (m).
    transition : (float, float), optional
        ``(T0, TD)``: the transition's window is shaded.
    system : str, optional
        Named in the title.
    every : int
        Every ``every``-th recorded row.
    """
    fig, ax = plt.subplots(figsize=(7, 4.5), layout="constrained")
    if transition is not None:
        t0, td = transition
        ax.axvspan(t0, t0 + td, color="0.92", label="transition")
    first = next(iter(runs.values()))
    time, planned = closest_distance(first, "_reference.", ("x_ref", "y_ref", "z_ref"), every)
    ax.plot(time, planned, color="k", linewidth=1.0, label=f"planned (references): min {planned.min():.3f} m")
    for k, (label, result) in enumerate(runs.items()):
        time, distance = closest_distance(result, every=every)
        ax.plot(time, distance, color=f"C{k}", label=f"{label}: min {distance.min():.3f} m")
    ax.axhline(d_star, color="C3", linestyle="--", label=f"d* = {d_star:g} m")
    if bound is not None:
        ax.axhline(bound, color="0.4", linestyle=":", label=f"CAPT bound {bound:.3f} m")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("closest distance between two quads [m]")
    ax.set_title(f"{system}: closest pair during the show" if system else "closest pair during the show")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    return fig
