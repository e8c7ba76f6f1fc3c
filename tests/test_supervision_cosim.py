"""The barrier filter and the exact evasive feedforward in co-simulation (master, pythonfmu or
native FMUs as built), on short horizons; the 20 s figures are measured by
bench/supervision_table.py (docs/supervision.md)."""

import itertools
import warnings

import numpy as np
import pytest

from quadfmi.views import plots
from quadfmi.master import simulate
from quadfmi.formation.summary import COLLISION_DISTANCE, positions, quad_names, summarize, watched_pairs
from quadfmi.ssp.reader import read_parameter_set, read_ssp

D_S = 1.2          # the cbf sets' d_s (quadfmi.ssp.formations.BARRIER_SUPERVISOR)


def run(archive, parameter_set, stop_time):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")          # the reciprocal wiring's algebraic-loop notice
        return simulate(archive, parameter_set=parameter_set, stop_time=stop_time)


def pair_minima(result):
    quads = quad_names(result)
    return {(a, b): float(np.min(np.linalg.norm(positions(result, a) - positions(result, b), axis=1)))
            for a, b in itertools.combinations(quads, 2)}


def formation_rms(result):
    """Per quad, the leader included, the RMS distance to its slot over the second half."""
    half = result["time"] >= result["time"][-1] / 2
    out = {}
    for quad in quad_names(result):
        slot = np.stack([result[f"{quad}_reference.{a}_ref"] for a in "xyz"], axis=1)
        error = np.linalg.norm(positions(result, quad) - slot, axis=1)[half]
        out[quad] = float(np.sqrt(np.mean(error ** 2)))
    return out


def every_supervisor(archive, name, value):
    return {f"{quad}_supervisor.{name}": value for quad in quad_names(run(archive, "cbf", 0.002))}


@pytest.fixture(scope="module")
def crossing(artefacts):
    return artefacts["crossing.ssp"]


@pytest.fixture(scope="module")
def arrowhead(artefacts):
    return artefacts["arrowhead.ssp"]


def test_crossing_brings_two_pairs_within_a_quarter_metre_without_supervision(crossing):
    minima = pair_minima(run(crossing, "example1", 5.0))
    assert sorted(minima.values())[1] < 0.25, minima
    assert sorted(minima.values())[2] > 1.0, minima          # and only those two


def test_crossing_with_the_barrier_filter_keeps_every_pair_above_09_d_s(crossing):
    result = run(crossing, "cbf", 6.0)
    minima = pair_minima(result)
    assert min(minima.values()) >= 0.9 * D_S, minima
    # the filter did act: each supervisor of a meeting pair was active
    summary = summarize(result)
    assert all(s["activations"] for s in summary["supervisors"] if s["quad"] != "leader")


def test_arrowhead_cbf_keeps_every_pair_above_one_metre_through_the_first_encounter(arrowhead):
    """Example 1 brings the followers within 0.04 m at 4.8 s; under the barrier filter no pair
    comes within 1.0 m over the first 8 s (the whole 20 s: docs/supervision.md)."""
    result = run(arrowhead, "cbf", 8.0)
    minima = pair_minima(result)
    assert min(minima.values()) >= 1.0, minima


#: run 779 of the Monte Carlo study (``bench/monte_carlo.py``, seed 19): of its 1000 starts the
#: one whose followers come closest with the paper's attitude gains in the supervisors (0.427 m;
#: run 728, the worst before issue 19's session-5 defaults, 1.283 m with them now)
REALISATION = {"leader_plant.x0": 0.05724235812280698, "leader_plant.y0": -0.729889994649521,
               "follower1_plant.x0": 11.19368310632601, "follower1_plant.y0": 1.597735274608296,
               "follower2_plant.x0": 8.45695616727761, "follower2_plant.y0": -0.9458812049453995}


@pytest.mark.parametrize("gains", ["cbf", "paper"])
def test_the_barrier_sets_attitude_gains_keep_d_s_where_the_papers_do_not(arrowhead, gains):
    """Both ways: with set ``cbf``'s attitude gains (D1 = 100 I, D2 = 20 I, in the supervisors and
    the tracking controllers) every pair stays beyond d_s; with the paper's D1 = D2 = 5 I in both
    the filter's kinks leave the command unrealised (the commanded condition holds, the realised
    one misses it by up to 1.7 m/s²) and the followers come within 0.9 d_s (0.427 m at 9.1 s).
    The two runs differ only in those twelve values per quad."""
    start = dict(REALISATION)
    if gains == "paper":
        start.update({f"{quad}_{role}.{name}": 5.0 for quad in ("leader", "follower1", "follower2")
                      for role in ("controller", "supervisor")
                      for name in ("D1_11", "D1_22", "D1_33", "D2_11", "D2_22", "D2_33")})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = simulate(arrowhead, parameter_set="cbf", stop_time=10.0, start_values=start)
    closest = min(pair_minima(result).values())
    if gains == "cbf":
        assert closest >= D_S, closest
    else:
        assert closest < 0.9 * D_S, closest


def test_distance_figure_shows_every_pair_who_watches_it_and_the_thresholds(arrowhead):
    system = read_ssp(arrowhead)
    ssd = system.ssd
    parameters = read_parameter_set(system, "cbf")
    result = run(arrowhead, "cbf", 2.0)
    summary = {**summarize(result), "watched_pairs": [list(p) for p in watched_pairs(ssd, parameters)]}
    figure = plots.formation_figures(result, summary, parameters, system="arrowhead", parameter_set="cbf")
    lines = figure["distances.png"].axes[0].get_lines()
    labels = {line.get_label(): line for line in lines}
    assert "d(leader, follower1), watched by follower1" in labels
    assert "d(leader, follower2), watched by follower2" in labels
    assert "d(follower1, follower2), watched by follower1 and follower2" in labels
    assert labels[f"collision: < {COLLISION_DISTANCE:g} m"].get_ydata()[0] == COLLISION_DISTANCE
    assert labels[f"d_s = {D_S:g} m (barrier filter)"].get_ydata()[0] == D_S
    assert not any(label.startswith("d* =") for label in labels)     # no paper-rule supervisor here
    for figure in figure.values():
        plots.close(figure)
    # under the paper's rule the leader pairs are nobody's: drawn dotted and said so
    parameters = read_parameter_set(system, "example2")
    summary["watched_pairs"] = [list(p) for p in watched_pairs(ssd, parameters)]
    figure = plots.formation_figures(result, summary, parameters)
    labels = {line.get_label(): line for line in figure["distances.png"].axes[0].get_lines()}
    assert labels["d(leader, follower1), not watched"].get_linestyle() == ":"
    assert labels["d(follower1, follower2), watched by follower2"].get_linestyle() == "-"
    assert "d* = 1.5 m" in labels
    for figure in figure.values():
        plots.close(figure)


def test_jerk_outputs_are_the_plants_jerk(arrowhead):
    """The supervisors' jx, jy, jz are the plant's jerk under the applied command, in and out of
    evasion: the central difference of the plant's acceleration output (rows k + 1 and k - 1;
    the plant's rows lag the supervisor's by a step) agrees with it to the first-order bound of
    a difference quotient under a held command, 2 h max|snap| (snap from the jerk itself), plus
    rounding, whether the supervisor passes the tracking command through or evades; the steps
    where the supervisor switches (the command jumps) are left out.  The bound is far below the jerk, so a zero, stale or
    tracking-only jerk fails."""
    result = run(arrowhead, "example2", 6.0)
    h = result["time"][1] - result["time"][0]
    eps = np.finfo(float).eps
    evaded = False
    for quad in ("leader", "follower1", "follower2"):
        active = result[f"{quad}_supervisor.active"].astype(bool)
        switch = np.zeros(len(active), dtype=bool)
        switch[1:] = active[1:] != active[:-1]
        near_switch = np.convolve(switch, np.ones(51), mode="same") > 0     # 25 ms each side
        keep = ~near_switch[2:]
        keep[:10] = False                                        # the first steps from rest
        for axis in "xy":               # the evasion's plane (z: the thrust's own ZOH dominates)
            acc = result[f"{quad}_plant.a{axis}"]
            jerk = result[f"{quad}_supervisor.j{axis}"]
            difference = (acc[2:] - acc[:-2]) / (2 * h)          # at row k + 1
            own = jerk[2:]                                       # the supervisor's at row k + 2
            snap = np.abs(np.diff(jerk[2:]))[keep[1:]] / h
            tol = 2 * h * snap.max() + 8 * eps * (np.abs(acc).max() + 10) / h
            error = np.abs(difference - own)
            # in and out of evasion: under evasion ȧ_cmd holds ȧ_d under the evasive thrust (the
            # tracking controller's partials of a_d); with the tracking controller's ȧ_d alone the
            # error was up to 5 % of the jerk's range (follower 2, y), above this bound
            assert np.all(error[keep] <= tol), (quad, axis)
            assert tol < (0.02 if np.any(keep & active[2:]) else 0.1) * np.abs(own[keep]).max(), (quad, axis)
        evaded |= bool(np.any(active[2:][keep]))
    assert evaded                                                 # checked under evasion too


def test_published_desired_rates_are_those_along_the_applied_command(arrowhead):
    """Each supervisor's ``ad_dot_applied_*`` (wired into its watchers' ``n<k>_ad_dot_*``: the
    rate of their split point ``a_d,j``) is the rate of its controller's ``a_d`` along the motion
    under the command it applies: the central difference of the controller's ``a_d`` output
    agrees with it to the difference quotient's second-order terms, ``h² (max|a_d⁽³⁾|/6 +
    2 max|∂a_d/∂v| max|jerk|)`` (the second: the held command over the two steps) (``a_d⁽³⁾`` from the published ``ad_ddot_applied``), in and out of
    the barrier filter (the steps near a switch left out), while the controller's own
    ``ad_dot``, computed for the tracking thrust, misses it under the filter by more than 30
    times that: it is what the watchers took before, and the error of their feedforward kicked
    the attitude loop (measured: 0.3 m/s² of the commanded acceleration not realised, a pair at
    1.04 m)."""
    result = run(arrowhead, "cbf", 6.0)
    h = result["time"][1] - result["time"][0]
    eps = np.finfo(float).eps
    for quad in ("follower1", "follower2"):
        active = result[f"{quad}_supervisor.active"].astype(bool)
        switch = np.zeros(len(active), dtype=bool)
        switch[1:] = active[1:] != active[:-1]
        keep = ~(np.convolve(switch, np.ones(51), mode="same") > 0)[1:-1]
        keep[:10] = False
        assert np.any(keep & active[1:-1])
        missed = 0.0
        for axis in "xy":
            ad = result[f"{quad}_controller.ad_{axis}"]
            difference = (ad[2:] - ad[:-2]) / (2 * h)
            third = np.abs(np.diff(result[f"{quad}_supervisor.ad_ddot_applied_{axis}"]))[1:][keep].max() / h
            coupling = (np.abs(result[f"{quad}_controller.ad_dv_{axis}"]).max()
                        * np.abs(result[f"{quad}_supervisor.j{axis}"]).max())
            tol = h * h * (third / 6 + 2 * coupling) + 8 * eps * (np.abs(ad).max() + 10) / h
            error = np.abs(difference - result[f"{quad}_supervisor.ad_dot_applied_{axis}"][1:-1])
            assert np.all(error[keep] <= tol), (quad, axis, error[keep].max(), tol)
            tracking = np.abs(difference - result[f"{quad}_controller.ad_dot_{axis}"][1:-1])[keep & active[1:-1]]
            missed = max(missed, tracking.max() / tol)
        assert missed > 30, (quad, missed)


def test_crossing_with_the_barrier_filter_forms_up_in_20_s_and_deadlocks_without_the_right_hand_rule(crossing):
    """Set ``cbf`` (right-hand rule, the leader yielding half of each pair's deficit) over 20 s:
    every pair >= 0.9 d_s and every quad's formation error RMS over the last 10 s below 0.3 m
    (measured: closest 1.255 m, RMS <= 0.073 m).  Without the rule (``cbf_turn = 0``, the filter
    before issue 19) the followers meeting head on stall beside each other: RMS above 1 m
    (measured 1.18 m)."""
    result = run(crossing, "cbf", 20.0)
    minima, rms = pair_minima(result), formation_rms(result)
    assert min(minima.values()) >= 0.9 * D_S, minima
    assert max(rms.values()) < 0.3, rms
    stalled = simulate(crossing, parameter_set="cbf", stop_time=20.0,
                       start_values=every_supervisor(crossing, "cbf_turn", 0.0))
    assert max(formation_rms(stalled).values()) > 1.0
    assert min(pair_minima(stalled).values()) >= 0.9 * D_S        # still safe, only stuck


def test_arrowhead_cbf_keeps_one_metre_at_the_formation_cost_of_the_papers_rule(arrowhead):
    """Over 20 s: every pair >= 1.0 m, and each follower's formation error RMS over the last
    10 s within twice example 2's or 0.05 m, whichever is larger.  (The right-hand rule's case
    both ways is the crossing's, below: here follower 1 forms without it too.)"""
    cbf, example2 = run(arrowhead, "cbf", 20.0), run(arrowhead, "example2", 20.0)
    assert min(pair_minima(cbf).values()) >= 1.0
    rms, paper = formation_rms(cbf), formation_rms(example2)
    for quad in ("follower1", "follower2"):
        assert rms[quad] <= max(2 * paper[quad], 0.05), (quad, rms[quad], paper[quad])


def test_sixquad_cbf_forms_followers_1_to_4_within_the_goal_and_follower_5_late(artefacts):
    """Six quads, set ``cbf``, 20 s: every pair >= d_s, followers 1-4's formation error RMS over
    the last 10 s within twice example 2's or 0.05 m, whichever is larger, and follower 5's below
    0.4 m (measured: 0.010 / 0.031 / 0.011 / 0.025 m, follower 5 0.335 m; with the rule's stall
    measure before, the share of the relative nominal pressing the pair together, follower 2
    0.078 m and follower 5 0.493 m).  Follower 5 misses 0.05 m for the reason measured in
    docs/supervision.md (its way to its slot passes its neighbours closer than d_s)."""
    sixquad = artefacts["sixquad.ssp"]
    cbf, example2 = run(sixquad, "cbf", 20.0), run(sixquad, "example2", 20.0)
    assert min(pair_minima(cbf).values()) >= D_S
    rms, paper = formation_rms(cbf), formation_rms(example2)
    for quad in ("follower1", "follower2", "follower3", "follower4"):
        assert rms[quad] <= max(2 * paper[quad], 0.05), (quad, rms[quad], paper[quad])
    assert rms["follower5"] < 0.4, rms
