"""``quadfmi run``'s plan: the archive its argument names (:func:`quadfmi.build.resolve_ssp`), its own
defaults over the library's (:func:`plan_run`: the output interval, the recording of a wide
system) and the cap on its steps (:func:`check_steps`)."""

from __future__ import annotations

from quadfmi import defaults
from quadfmi.build import resolve_ssp
from quadfmi.errors import UserError
from quadfmi.master.plan import RunPlan, make_plan
from quadfmi.ssp.reader import output_count, read_ssp
from quadfmi.views.flight import CONTROLS_COLUMNS

__all__ = ["MAX_STEPS", "VIEW_OUTPUTS", "WIDE_RECORDING", "check_steps", "default_recording", "plan_run"]


#: The most communication steps a run takes unless forced (``--force``): 10^8 steps is 27.8 h
#: of simulated time at 1 ms, hours of wall time even for the paper's three quads.
MAX_STEPS = 10 ** 8
#: Above this many outputs a run records by default only :data:`VIEW_OUTPUTS`, in ``results.npy``:
#: the 7,700 of a 100-quad formation without the radio (77 a quad; about 40 quads with it, whose
#: radios add about 113 a quad). Every output as CSV costs more than a fifth of the step loop's
#: speed above it on one thread, and it keeps the second core from a second thread
#: (docs/benchmarks.md#a-thousand-quads).
WIDE_RECORDING = 7700
#: What the views need (``--outputs`` patterns): positions, attitudes, the supervisors' activity,
#: and the references the top view and the formation error are drawn against.
VIEW_OUTPUTS = ("*_plant.[xyz]", "*_plant.phi", "*_plant.theta", "*_plant.psi", "*_supervisor.active",
                "*_reference.[xyz]_ref")


def default_recording(plan: RunPlan, figures_for=()) -> RunPlan:
    """``plan`` with the outputs and results format of ``quadfmi run`` where the user gave none
    (``None``): every output as CSV, or, when the system has more than :data:`WIDE_RECORDING`
    outputs (:func:`~quadfmi.ssp.reader.output_count`), the :data:`VIEW_OUTPUTS` it has as
    ``.npy``, and the controls (:data:`quadfmi.views.flight.CONTROLS_COLUMNS`) of the quads ``figures_for`` names."""
    if plan.outputs is not None and plan.results_format is not None:
        return plan
    if output_count(plan.system) <= WIDE_RECORDING:
        return plan.replace(results_format=plan.results_format or "csv")
    roles = {e.name.rpartition("_")[2] for e in plan.system.ssd.system.elements}   # plant, supervisor, ...
    views = [p for p in VIEW_OUTPUTS if p[2:].partition(".")[0] in roles]
    views += [f"{quad}_{p}" for quad in figures_for for p in CONTROLS_COLUMNS if "supervisor" in roles]
    return plan.replace(outputs=views if plan.outputs is None else plan.outputs,
                        results_format=plan.results_format or "npy")


def plan_run(ssp, parameter_set: str | None = None, stop_time: float | None = None, step: float | None = None,
             start_values: dict | None = None, output_interval: float | None = None, outputs=None,
             results_format: str | None = None, threads: int | None = None, algorithm: str | None = None,
             scenario=None, engine: str | None = None, figures_for=()) -> RunPlan:
    """The plan of a ``quadfmi run`` of ``ssp`` (an archive, a source folder packed first, or the
    name of a committed system): :func:`quadfmi.master.plan.make_plan` with ``quadfmi run``'s own
    defaults, the output interval :data:`quadfmi.defaults.RUN_OUTPUT_INTERVAL` and
    :func:`default_recording` (with the quads ``figures_for`` names). A
    :class:`~quadfmi.master.plan.RunPlan` is returned as it is (no option may be given beside it)."""
    if isinstance(ssp, RunPlan):
        given = [name for name, value in locals().items() if name not in ("ssp", "figures_for") and value is not None]
        if given:
            raise TypeError(f"{', '.join(given)}: given beside a RunPlan, which holds them already")
        return ssp
    return default_recording(make_plan(
        read_ssp(resolve_ssp(ssp)), parameter_set=parameter_set, stop_time=stop_time, step=step,
        start_values=start_values, outputs=outputs, results_format=results_format, threads=threads,
        output_interval=defaults.RUN_OUTPUT_INTERVAL if output_interval is None else output_interval,
        algorithm=algorithm, scenario=scenario, engine=engine), figures_for)


def check_steps(steps: int, force: bool = False) -> None:
    """Refuse (:class:`~quadfmi.errors.UserError`) a run of more than :data:`MAX_STEPS` steps,
    unless ``force``."""
    if steps > MAX_STEPS and not force:
        raise UserError(f"{steps:.3g} communication steps is more than the {MAX_STEPS:.0e} a run may take "
                        "(a larger --step or a shorter --stop-time; --force to run it anyway)")
