"""The coupling algorithm as a choice (:mod:`quadfmi.master.algorithm`): Jacobi against libcosim,
Gauss-Seidel the default, the threads' graph from the algorithm's fresh reads.

libcosim (``libcosimpy``) steps Jacobi, every input as of ``t_k``. It counts time in integer
nanoseconds and hands the FMUs ``t_k = (k h_ns) / 1e9``, where the master computes
``start + k h``: at h = 1 ms the two differ by one unit in the last place at some ``k`` (the
first at k = 9), the reference's path ``cos 0.2 t`` with them. At h = 2**-9 s (1953125 ns) both
are exact binary fractions, the same doubles, and the runs are bitwise one.
"""

from __future__ import annotations

import numpy as np
import pytest

from quadfmi.errors import SSPError
from quadfmi.master import Simulation, simulate
from quadfmi.master.schedule import dependencies

pytest.importorskip("libcosimpy")
from quadfmi import engines  # noqa: E402

#: a step whose multiples are exact in binary and in whole nanoseconds
EXACT_STEP = 2.0 ** -9
#: the issue's bound on the master in Jacobi against libcosim at 1 ms (measured 1.2e-14 m over 2 s)
ROUNDING = 1e-9


@pytest.fixture(scope="module")
def arrowhead(artefacts):
    return artefacts["arrowhead.ssp"]


# Example 2 to 4 s: through its supervisor's switch-on at 3.71 s
@pytest.mark.parametrize("parameter_set, stop_time", [("example1", 2.0), ("example2", 4.0)])
def test_jacobi_is_libcosim_bitwise_when_their_times_are_the_same_doubles(arrowhead, parameter_set, stop_time):
    positions = engines.plant_positions()
    theirs = engines.run_libcosim(arrowhead, parameter_set, stop_time, EXACT_STEP, variables=positions)
    ours = simulate(arrowhead, parameter_set=parameter_set, stop_time=stop_time, step=EXACT_STEP,
                    algorithm="jacobi")
    for column in positions:
        assert np.array_equal(ours[column], theirs[column]), column


def test_jacobi_agrees_with_libcosim_at_1ms_to_rounding_and_gauss_seidel_does_not(arrowhead):
    positions = engines.plant_positions()
    theirs = engines.run_libcosim(arrowhead, "example1", 2.0, 1e-3, variables=positions)
    gap = {algorithm: max(float(np.max(np.abs(simulate(arrowhead, parameter_set="example1", stop_time=2.0,
                                                                 algorithm=algorithm)[c] - theirs[c])))
                          for c in positions)
           for algorithm in ("jacobi", "gauss-seidel")}
    assert gap["jacobi"] < ROUNDING
    # Gauss-Seidel's commands arrive two steps earlier: an O(h) difference, millimetres here
    assert gap["gauss-seidel"] > 1e-4


def test_gauss_seidel_is_the_default_bitwise(arrowhead):
    default = simulate(arrowhead, parameter_set="example2", stop_time=1.0)
    chosen = simulate(arrowhead, parameter_set="example2", stop_time=1.0, algorithm="gauss-seidel")
    assert default.tobytes() == chosen.tobytes()


def test_the_threads_graph_follows_the_algorithm(arrowhead):
    """Under Jacobi no component reads another's output of the same step: every component of a
    step is independent (the threads' graph has no edge); Gauss-Seidel chains each quad."""
    producers = {}
    for algorithm in ("jacobi", "gauss-seidel"):
        with Simulation(arrowhead, stop_time=0.01, algorithm=algorithm) as sim:
            names = [inst.name for inst in sim.order]
            producers[algorithm] = {names[i]: {names[j] for j in before}
                                    for i, before in enumerate(dependencies(sim.order, len(sim.columns)))}
    assert all(not before for before in producers["jacobi"].values())
    chain = producers["gauss-seidel"]
    assert "leader_reference" in chain["leader_controller"]
    assert "leader_supervisor" in chain["leader_plant"]


def test_jacobi_on_two_threads_is_bitwise_jacobi_on_one(arrowhead):
    """A graph with no edge: the threads step any component at any moment of the step."""
    one, two = (simulate(arrowhead, parameter_set="example2", stop_time=1.0, algorithm="jacobi", threads=n)
                for n in (1, 2))
    assert one.tobytes() == two.tobytes()


def test_unknown_algorithm_is_one_line_naming_the_choices(arrowhead):
    with pytest.raises(SSPError, match=r"^algorithm 'newton': use one of gauss-seidel, jacobi$"):
        simulate(arrowhead, stop_time=0.01, algorithm="newton")
