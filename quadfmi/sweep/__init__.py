"""`quadfmi sweep`: parameter sweeps and Monte Carlo studies of a formation on Dask.

Library entry point: :func:`sweep` (:mod:`quadfmi.sweep.runner`). Every run is one :func:`quadfmi.master.simulate` of the
same ``.ssp`` with the varied values given as start values, summarised on the fly by
:class:`quadfmi.formation.summary.RunSummary` (pair minima, supervisor activity, formation error; the
master records almost nothing else). The runs go to a Dask cluster: by default a
``LocalCluster`` of worker processes, one per core and one thread each, or an existing cluster
(``scheduler="tcp://host:port"`` or ``client=``). The archive travels to the workers inside a
worker plugin (:class:`ArchiveOnWorker`, no shared file system assumed): each worker writes it
once into a temporary folder, removed when the worker closes, and every run on that worker
reads it from there.

Files written into the output folder:

``sweep.json``
    What the sweep is (the SSP's name and SHA-256 digest, the parameter set, stop time and step,
    the grid, the distributions, the number of samples and the seed, the collision threshold) and
    the versions of quadfmi, fmpy, dask, distributed and numpy. Written before the first run.
``sweep.csv``
    One row per run, appended and flushed as each run finishes, in the order they finish (the
    ``run`` column is the point's index). Columns: ``run``, the varied values, ``status``
    (``ok`` / ``error``) and ``message``, ``min_distance`` and ``collided`` over all pairs, per
    pair ``<a>-<b>.min_distance``, ``.t_min`` and ``.collided`` (distance below
    ``collision_distance`` of ``sweep.json``), per supervised quad ``<quad>.activations`` (count)
    and ``.active_time`` (s), per follower ``<quad>.formation_error_rms`` (m, second half of the
    run), per quad with a slot ``<quad>.final_error`` (m, at the end), ``wall_seconds`` (the run on its worker) and ``worker``.
``sweep.png``
    The metric against one varied parameter (a line), two (a heatmap) or, for sampled studies,
    its histogram with the collision rate.

Resume: with the same settings, a second call (the same command) reads ``sweep.csv`` and runs
only the points without a row; a killed sweep loses at most the runs in flight, because a row is
on disk as soon as its run ends. A run that fails is recorded with ``status = error`` and its
message, and the sweep goes on.
"""

from quadfmi.sweep.cli import ProgressBar, sweep_cli
from quadfmi.sweep.figure import sweep_figure
from quadfmi.sweep.points import DISTRIBUTIONS, SweepError, parse_sample, parse_vary, sweep_points
from quadfmi.sweep.runner import read_sweep, sweep
from quadfmi.sweep.table import IDENTITY_KEYS, SWEEP_CSV, SWEEP_FIGURE, SWEEP_JSON
from quadfmi.sweep.workers import ArchiveOnWorker, run_point

__all__ = ["DISTRIBUTIONS", "IDENTITY_KEYS", "SWEEP_CSV", "SWEEP_FIGURE", "SWEEP_JSON", "ArchiveOnWorker",
           "ProgressBar", "SweepError", "parse_sample", "parse_vary", "read_sweep", "run_point", "sweep",
           "sweep_cli", "sweep_figure", "sweep_points"]
