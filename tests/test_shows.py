"""Shows: the reference law's transition between two offsets, CAPT's assignment and its separation
bound on the project's layouts, and the supervisors wired by the planned paths."""

import math
import sys

import numpy as np
import pytest

from quadfmi.laws.reference import LINE, PathParameters, Transition, slot_reference, smoothstep_jet
from quadfmi.ssp.formations import slot_offsets
from quadfmi.ssp.shows import (capt_assignment, capt_bound, closest_approach, planned_offsets, read_slot_file,
                               shape_offsets, show_formation)
from test_reference import assert_derivative

EPS = sys.float_info.epsilon
PATHS = {"circle": PathParameters(), "line": PathParameters(path=LINE, speed_x=0.8, speed_y=-0.6)}
#: from (-1, 1) to (2.5, -3) between 1 s and 5 s
TRANSITION = Transition(2.5, -3.0, 1.0, 4.0)


@pytest.mark.parametrize("name", PATHS)
@pytest.mark.parametrize("t", [1.4, 3.0, 4.7])
def test_transition_derivatives_are_the_finite_differences_of_the_ones_below(name, t):
    pp = PATHS[name]
    def comp(k, i):
        return lambda s: slot_reference(pp, s, -1.0, 1.0, TRANSITION)[3 * k + i]
    scale = 1.0 + max(abs(v) for v in slot_reference(pp, t, -1.0, 1.0, TRANSITION)[:15])
    for k in range(4):                  # position -> velocity -> acceleration -> jerk -> snap
        for i in range(2):
            assert_derivative(comp(k, i), comp(k + 1, i), t, 1e-3, scale)


def test_smoothstep_ends_and_derivatives():
    """s(0) = 0, s(1) = 1 and its derivatives 1-4 exactly zero at both ends; each the derivative
    of the one below (by differences in τ)."""
    assert smoothstep_jet(0.0) == [0.0] * 5
    assert smoothstep_jet(1.0) == [1.0, 0.0, 0.0, 0.0, 0.0]
    for tau in (0.1, 0.5, 0.77):
        for k in range(4):
            assert_derivative(lambda x, k=k: smoothstep_jet(x)[k], lambda x, k=k: smoothstep_jet(x)[k + 1],
                              tau, 1e-3, 20000.0)


@pytest.mark.parametrize("name", PATHS)
def test_transition_is_continuous_to_the_snap_at_its_ends(name):
    """At T0 the transition's outputs are the start offset's, at T0 + TD the goal's (to rounding);
    just inside, the k-th derivative's departure from them shrinks at least linearly in the time
    from the end (s^(j) ~ τ^(5-j)): a jump of the snap would stay as δ shrinks."""
    pp = PATHS[name]
    t0, td = TRANSITION.start, TRANSITION.duration
    start = lambda t: slot_reference(pp, t, -1.0, 1.0)
    goal = lambda t: slot_reference(pp, t, TRANSITION.goal_offset_x, TRANSITION.goal_offset_y)
    moving = lambda t: slot_reference(pp, t, -1.0, 1.0, TRANSITION)
    for end, fixed, side in ((t0, start, 1.0), (t0 + td, goal, -1.0)):
        floor = 64 * EPS * (1.0 + max(abs(v) for v in fixed(end)[:15]))
        assert max(abs(a - b) for a, b in zip(moving(end), fixed(end))) <= floor
        for k in range(5):
            departure = [max(abs(moving(end + side * d)[3 * k + i] - fixed(end + side * d)[3 * k + i])
                             for i in range(2)) for d in (1e-2 * td, 1e-3 * td)]
            assert departure[1] <= departure[0] / 5 + floor, (end, k, departure)


def test_no_transition_is_the_law_without_one():
    """TD = 0: the law of the fixed offset, bit for bit (what the generated no-transition variant
    traces); before and after a transition the offsets it ends at."""
    pp = PATHS["circle"]
    for t in (0.0, 2.3, 17.0):
        assert slot_reference(pp, t, -1.0, 1.0, Transition(5.0, 5.0, 1.0, 0.0)) == slot_reference(pp, t, -1.0, 1.0)
    after = slot_reference(pp, 9.0, -1.0, 1.0, TRANSITION)
    want = slot_reference(pp, 9.0, TRANSITION.goal_offset_x, TRANSITION.goal_offset_y)
    assert max(abs(a - b) for a, b in zip(after, want)) <= 64 * EPS * 20.0


def test_reference_fmu_flies_the_transition(controller_fmus):
    """The generated FormationReference.fmu with a transition is the law (to the C's reassociation,
    as tests/test_controller_fmus.py allows), before, during and after it."""
    from quadfmi.fmu.controllers import FMUInstance

    pp = PathParameters(path=LINE, speed_x=0.8, speed_y=-0.6)
    inst = FMUInstance(controller_fmus["FormationReference.fmu"], "show", integer=dict(path=LINE),
                       real=dict(speed_x=0.8, speed_y=-0.6, offset_x=-1.0, offset_y=1.0, goal_offset_x=2.5,
                                 goal_offset_y=-3.0, transition_start=1.0, transition_duration=4.0))
    names = inst.names("output")
    try:
        h = 0.25
        for k in range(24):                     # after doStep(t, h) the outputs are the law's at t
            inst.fmu.doStep(k * h, h)
            want = slot_reference(pp, k * h, -1.0, 1.0, TRANSITION)
            scale = max(abs(w) for w in want)
            got = inst.get(names)
            assert max(abs(g - w) for g, w in zip(got, want)) <= 1e-12 * scale, (k * h, got, want)
    finally:
        inst.free()


# -- CAPT on the project's layouts -------------------------------------------------------------

SHOWS = [("grid", "disc", 48), ("grid", "ring", 48), ("disc", "grid", 250), ("vee", "grid", 25),
         ("grid", "disc", 1000)]


@pytest.mark.parametrize("layout, to, n", SHOWS)
def test_planned_paths_keep_the_capt_bound(layout, to, n):
    """Over the whole show (the smoothstep sampled finely, and the exact closest approach of the
    straight paths) no pair comes closer than D_A D_B / sqrt(D_A² + D_B²)."""
    show = show_formation(n, layout, to)
    first = np.array([q.offset for q in show.quads])
    goal = np.array([q.goal_offset for q in show.quads])
    bound = capt_bound(first, goal)
    closest = closest_approach(first, goal)
    np.fill_diagonal(closest, np.inf)
    assert closest.min() >= bound * (1 - 1e-12)
    if n <= 250:
        t0, td = show.path["transition_start"], show.path["transition_duration"]
        sampled = planned_offsets(show, np.linspace(t0, t0 + td, 201))
        for offsets in sampled[::10]:
            d = np.linalg.norm(offsets[:, None] - offsets[None], axis=2)
            np.fill_diagonal(d, np.inf)
            assert d.min() >= bound * (1 - 1e-12)
        assert sampled[0] == pytest.approx(first, abs=0) and sampled[-1] == pytest.approx(goal, abs=1e-12)


def test_an_assignment_that_is_not_capt_breaks_the_bound():
    """The bound is the optimal assignment's: the slots paired in list order (both shapes nearest
    the leader first) cross (closest approach 0), and so does the optimum with two goals swapped."""
    first = np.array(slot_offsets(48, "grid", 2.0))
    goal = np.array(slot_offsets(48, "disc", 2.0))
    goal = goal - goal.mean(axis=0) + first.mean(axis=0)
    listed = closest_approach(first, goal)
    np.fill_diagonal(listed, np.inf)
    assert listed.min() < capt_bound(first, goal)
    best = goal[capt_assignment(first, goal)]
    # two quads whose goals cross when swapped: the pair of first-shape neighbours 2 m apart whose
    # goals are farthest apart along their line
    i, j = max(((i, j) for i in range(48) for j in range(i) if math.dist(first[i], first[j]) < 2.01),
               key=lambda p: np.dot(first[p[0]] - first[p[1]], best[p[0]] - best[p[1]]))
    swapped = best.copy()
    swapped[[i, j]] = swapped[[j, i]]
    crossed = closest_approach(first, swapped)
    np.fill_diagonal(crossed, np.inf)
    assert crossed.min() < capt_bound(first, goal)


def test_supervisors_watch_the_closest_planned_paths():
    """Each follower watches the earlier quads of smallest closest approach over the show, which
    differ from the nearest slots of the first shape."""
    show = show_formation(48, "grid", "disc")
    first = np.array([q.offset for q in show.quads])
    goal = np.array([q.goal_offset for q in show.quads])
    closest = closest_approach(first, goal)
    index = {q.name: k for k, q in enumerate(show.quads)}
    changed = 0
    for i, quad in enumerate(show.quads[1:], start=1):
        want = sorted(range(i), key=lambda j: (closest[i, j], j))[:2]
        assert [index[n] for n in quad.watches] == want
        by_slot = sorted(range(i), key=lambda j: (math.dist(first[i], first[j]), j))[:2]
        changed += want != by_slot
    assert changed > 0


def test_slot_file_shapes(tmp_path):
    path = tmp_path / "slots.txt"
    path.write_text("# xi, gamma\n0, 0\n2, 0\n\n0 2\n2, 2  # last\n")
    assert read_slot_file(path, 4).tolist() == [[0, 0], [2, 0], [0, 2], [2, 2]]
    show = show_formation(4, "grid", str(path), name="square")
    assert sorted(q.goal_offset for q in show.quads) == sorted(tuple(p) for p in (shape_offsets(str(path), 4, 2.0)
                                                                                   - [1.0, 1.0] + np.mean(
        [q.offset for q in show.quads], axis=0)))
    for text, message in (("0, 0\n1, x\n", "line 2"), ("0, 0\n", "1 slots for 2 quads"),
                          ("0, 0\n0, 0\n", "the same point"), ("0, 0\n1e9, 0\n", "line 2")):
        path.write_text(text)
        with pytest.raises(ValueError, match=message):
            read_slot_file(path, 2)
    with pytest.raises(ValueError, match="neither a layout"):
        shape_offsets(str(tmp_path / "missing.txt"), 2, 2.0)


def test_a_show_flies_its_plan_and_keeps_apart(artefacts, tmp_path, capsys):
    """``quadfmi formation --to``'s system co-simulated (supervisors off): the reference FMUs fly
    the planned offsets (on the straight path along x, the world is the path point plus the
    offset), and at every step every plant pair is at least CAPT's bound less the difference of
    the two quads' tracking errors apart (the triangle inequality: what is left to the
    supervisors; the common error of starting at rest under a moving path cancels)."""
    from quadfmi.cli import main
    from quadfmi.master import simulate
    from quadfmi.ssp.shows import LINE_PATH
    from quadfmi.ssp.writer import pack_ssp

    out = tmp_path / "show9"
    assert main(["formation", "--quads", "9", "--layout", "grid", "--to", "disc", "--path", "line",
                 "--transition-start", "0.5", "--transition-duration", "3", "--out", str(out)]) == 0
    assert "grid-to-disc9: 9 quads" in capsys.readouterr().out
    ssp = pack_ssp(out, artefacts["QuadPlant.fmu"].parent, tmp_path / "show9.ssp")
    result = simulate(ssp, parameter_set="example1", stop_time=4.0, outputs=["*_plant.[xyz]", "*_reference.[xy]_ref"])
    show = show_formation(9, "grid", "disc", transition_start=0.5, transition_duration=3.0, path=LINE_PATH)
    # the row at t_k holds the outputs of the step from t_(k-1): the reference's at t_(k-1)
    held = np.maximum(result["time"] - show.step, 0.0)
    plan = planned_offsets(show, held)
    names = [q.name for q in show.quads]
    references = np.stack([np.column_stack([result[f"{q}_reference.{a}_ref"] for a in "xy"]) for q in names], axis=1)
    path = np.column_stack([held, 0.0 * held])[:, None]
    assert np.abs(references - path - plan).max() <= 1e-12 * 10
    plants = np.stack([np.column_stack([result[f"{q}_plant.{a}"] for a in "xy"]) for q in names], axis=1)
    errors = plants - references
    bound = capt_bound(np.array([q.offset for q in show.quads]), np.array([q.goal_offset for q in show.quads]))
    for i in range(9):
        for j in range(i):
            d = np.linalg.norm(plants[:, i] - plants[:, j], axis=1)
            slack = d - (bound - np.linalg.norm(errors[:, i] - errors[:, j], axis=1))
            assert slack.min() >= -1e-9, (names[i], names[j], d.min(), bound)


@pytest.mark.parametrize("arguments, message", [
    (["--to", "star"], "shape 'star': neither a layout"),
    (["--to", "disc", "--transition-duration", "0"], "transition duration = 0.0 s must be > 0"),
    (["--to", "disc", "--transition-start", "nan"], "transition start = nan s"),
    (["--transition-duration", "5"], "need --to"),
])
def test_bad_show_requests_are_one_line(tmp_path, capsys, arguments, message):
    from quadfmi.cli import main

    assert main(["formation", "--quads", "4", *arguments, "--out", str(tmp_path / "bad")]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err and not (tmp_path / "bad").exists()
