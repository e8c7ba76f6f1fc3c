"""Stability analysis of the closed loop with python-control (issue 5).

* :mod:`~quadfmi.analysis.error_dynamics` — eq. (13) as ``control.nlsys``, its linearisation
  (``control.linearize`` and closed form), poles, verdict, Lyapunov matrix, region of attraction.
* :mod:`~quadfmi.analysis.sampled` — plant (3) + tracking law at hover, zero-order hold,
  spectral radius against the communication step and the largest stable step.
* :mod:`~quadfmi.analysis.params` — gain sets from an SSP's ``.ssv`` parameter sets.
* :mod:`~quadfmi.analysis.report` — the whole analysis as a dictionary, text and figures.
* :mod:`~quadfmi.analysis.cosim` — one quad's FMUs co-simulated at hover, for comparison.
* :mod:`~quadfmi.analysis.delay` — the delay margins of eq. (25) and the barrier filter's loop
  with the neighbour's information ``L`` steps old (``z^-L``, PM/ω_c, Padé);
  :mod:`~quadfmi.analysis.delay_cli` — ``quadfmi stability --latency``.
* :func:`stability_cli` — ``quadfmi stability``.
"""

from quadfmi.analysis.cli import stability_cli
from quadfmi.analysis.error_dynamics import (analytic_poles, error_dynamics_jacobian, error_dynamics_rhs,
                                             error_dynamics_system, linearized_error_dynamics, lyapunov_matrix,
                                             region_of_attraction_estimate, stability_verdict)
from quadfmi.analysis.gains import PAPER_GAINS, condition_violations, make_gains
from quadfmi.analysis.report import analyse, format_report
from quadfmi.analysis.sampled import closed_loop_matrices, largest_stable_step, sampled_closed_loop, spectral_radius

__all__ = [
    "stability_cli", "analytic_poles", "error_dynamics_jacobian", "error_dynamics_rhs", "error_dynamics_system",
    "linearized_error_dynamics", "lyapunov_matrix", "region_of_attraction_estimate", "stability_verdict",
    "PAPER_GAINS", "condition_violations", "make_gains", "analyse", "format_report", "closed_loop_matrices",
    "largest_stable_step", "sampled_closed_loop", "spectral_radius",
]
