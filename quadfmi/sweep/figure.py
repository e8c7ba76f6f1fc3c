"""The figure of a sweep (``sweep.png``)."""

from __future__ import annotations

import numpy as np

from quadfmi.formation.summary import COLLISION_DISTANCE

def sweep_figure(table, vary: list[str], sampled: bool, metric: str = "min_distance",
                 collision_distance: float = COLLISION_DISTANCE, system: str | None = None,
                 parameter_set: str | None = None):
    """The figure of a sweep's table: a line, a heatmap, or a histogram.

    Parameters
    ----------
    table : pandas.DataFrame
        The sweep's rows (:func:`sweep`'s result); failed runs are left out of the figure.
    vary : list of str
        The varied (grid) columns: one gives a line of ``metric`` against it, two a heatmap
        with the value in each cell; otherwise (sampled studies, larger grids) a histogram of
        ``metric`` over the runs.
    sampled : bool
        Whether the sweep drew samples (then the histogram, whatever ``vary``).
    metric : str
        The column shown.
    collision_distance : float
        Drawn as a line (the ``collided`` threshold); the histogram's title gives the collision
        rate: the share of runs whose ``metric`` is below it.
    system, parameter_set : str, optional
        Named in the title.
    """
    import matplotlib.pyplot as plt

    from quadfmi.views.plots import figure_title

    ok = table[table["status"] == "ok"]
    failed = len(table) - len(ok)
    unit = " (m)" if metric.endswith("distance") or metric.endswith("_rms") else ""
    label = f"{metric}{unit}"
    figure, ax = plt.subplots(figsize=(6.4, 4.8), layout="constrained")
    if not sampled and len(vary) == 1:
        ordered = ok.sort_values(vary[0])
        ax.plot(ordered[vary[0]], ordered[metric], "o-")
        ax.axhline(collision_distance, color="red", linestyle="--", label=f"collision ({collision_distance} m)")
        ax.set_xlabel(vary[0])
        ax.set_ylabel(label)
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.15), fontsize="small")
        what = f"against {vary[0]}"
    elif not sampled and len(vary) == 2:
        shown = table[metric].where(table["status"] == "ok")
        grid = table.assign(shown=shown).pivot_table(index=vary[1], columns=vary[0], values="shown",
                                                     aggfunc="first", dropna=False)
        cells = grid.to_numpy(dtype=float)
        image = ax.imshow(cells, origin="lower", aspect="auto", cmap="viridis")
        middle = np.nanmean(cells) if np.isfinite(cells).any() else 0.0
        for (i, j), value in np.ndenumerate(cells):
            ax.text(j, i, f"{value:.2f}" if np.isfinite(value) else "failed", ha="center", va="center",
                    fontsize="small", color="black" if not np.isfinite(value) or value >= middle else "white")
        ax.set_xticks(range(grid.shape[1]), [f"{v:g}" for v in grid.columns])
        ax.set_yticks(range(grid.shape[0]), [f"{v:g}" for v in grid.index])
        ax.set_xlabel(vary[0])
        ax.set_ylabel(vary[1])
        figure.colorbar(image, ax=ax, label=label)
        what = f"over {vary[0].rpartition('.')[2]} x {vary[1].rpartition('.')[2]}"
    else:
        values = ok[metric].to_numpy(dtype=float)
        collided = int(np.count_nonzero(values < collision_distance))
        ax.hist(values, bins=max(10, min(50, len(values) // 4)), color="0.4")
        ax.axvline(collision_distance, color="red", linestyle="--", label=f"collision ({collision_distance} m)")
        ax.set_xlabel(label)
        ax.set_ylabel("runs")
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.15), fontsize="small")
        what = f"{len(values)} runs, {collided} collided ({100 * collided / max(1, len(values)):.1f}%)"
    if failed:
        what += f", {failed} failed"
    ax.set_title(f"{figure_title(metric, system, parameter_set)}\n{what}", fontsize="medium")
    return figure
