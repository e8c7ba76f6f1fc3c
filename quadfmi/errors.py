"""The errors that several layers share (no imports of the project: every module may use them).

``UserError``
    a mistake in what the user asked for (an argument, a path): the command line prints it as
    one line and exits with status 2.
``SSPError``
    the SSP system, its parameter sets or the run settings are unusable; raised before the run
    starts, also a user mistake (one line, exit 2).
``SimulationError``
    an FMU failed, or an output became non-finite, during the run (exit 1).
"""

from __future__ import annotations


class UserError(Exception):
    """A problem with the user's input: printed as one line, exit status 2."""


class SSPError(UserError, ValueError):
    """The SSP, its parameter sets or the run settings are unusable (raised before the run starts)."""


class SimulationError(RuntimeError):
    """An FMU failed or produced a non-finite output during the run.

    ``partial`` holds the rows recorded before the failure (the structured array
    :func:`quadfmi.master.simulate` would have returned), or None when the run failed before its
    first step.
    """

    partial = None
