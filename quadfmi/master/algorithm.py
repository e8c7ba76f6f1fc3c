"""The coupling algorithm: within a step, which inputs a component reads fresh.

The connection graph fixes the step order (:func:`quadfmi.master.ordering.order_components`) and, with it,
which outputs *can* be read fresh: those with direct feedthrough of components earlier in the
order. The algorithm decides which of them *are* (libcosim's ``algorithm`` seam, apart from the
execution that owns the components):

* :data:`GAUSS_SEIDEL` (the default) reads every one it can fresh: each quad steps reference ->
  controller -> supervisor -> plant and the plant integrates ``[t_k, t_k + h)`` with the commands
  computed from its own state at ``t_k``, with no step of delay;
* :data:`JACOBI` reads every input as of ``t_k``, as libcosim, ecos and fmpy's ``simulate_ssp``
  do: the components of a step are independent of each other, and each feedthrough hop between
  components delays a signal by one step.

The threads of the step loop (:mod:`quadfmi.master.schedule`) follow from the reads the
algorithm leaves fresh, so they stay a property of the graph the algorithm makes.
"""

from __future__ import annotations

from dataclasses import dataclass

from quadfmi.errors import SSPError

__all__ = ["Algorithm", "GAUSS_SEIDEL", "JACOBI", "ALGORITHMS", "coupling_algorithm"]


@dataclass(frozen=True)
class Algorithm:
    """A fixed-step coupling algorithm.

    Parameters
    ----------
    name : str
        Its name (``simulate(algorithm=...)``, ``quadfmi run --algorithm``).
    fresh : bool
        Whether an input is read fresh (this step's value) when its source can give one: an
        output with direct feedthrough of a component earlier in the step order.
    """

    name: str
    fresh: bool

    def reads_fresh(self, feedthrough: bool, earlier: bool) -> bool:
        """Whether an input is read fresh from a source output with ``feedthrough`` (it depends on
        an input of the step) of a component ``earlier`` in the step order."""
        return self.fresh and feedthrough and earlier


GAUSS_SEIDEL = Algorithm("gauss-seidel", fresh=True)
JACOBI = Algorithm("jacobi", fresh=False)
#: the algorithms by name
ALGORITHMS = {a.name: a for a in (GAUSS_SEIDEL, JACOBI)}


def coupling_algorithm(choice: str | Algorithm | None) -> Algorithm:
    """The :class:`Algorithm` of ``choice``: one, its name, or None (Gauss-Seidel); an
    :class:`~quadfmi.errors.SSPError` naming the choices for any other."""
    if choice is None:
        return GAUSS_SEIDEL
    if isinstance(choice, Algorithm):
        return choice
    if isinstance(choice, str) and choice.lower() in ALGORITHMS:
        return ALGORITHMS[choice.lower()]
    raise SSPError(f"algorithm {choice!r}: use one of {', '.join(ALGORITHMS)}")
