"""Generated formations of any size (quadfmi.ssp.formations.generate_formation, ``quadfmi formation``)."""

from __future__ import annotations

import itertools
import json
import math
import shutil

import numpy as np
import pytest

from quadfmi.cli import main
from quadfmi.master import simulate
from quadfmi.ssp.formations import ARROWHEAD, SUPERVISOR_NEIGHBOUR_SLOTS, generate_formation, slot_offsets
from quadfmi.ssp.reader import read_parameter_set
from quadfmi.ssp.writer import SSD_NAME, pack_ssp


def test_vee_of_three_at_unit_spacing_is_the_papers_arrowhead():
    assert slot_offsets(3, "vee", 1.0) == [q.offset for q in ARROWHEAD.quads]


@pytest.mark.parametrize("layout", ["grid", "vee"])
@pytest.mark.parametrize("n", [1, 2, 5, 12, 48])
def test_slots_are_distinct_at_least_a_spacing_apart_the_leader_first(layout, n):
    offsets = slot_offsets(n, layout, 2.0)
    assert len(offsets) == n and offsets[0] == (0.0, 0.0)
    assert min((math.dist(a, b) for a, b in itertools.combinations(offsets, 2)), default=2.0) >= 2.0 - 1e-12
    assert all(xi <= 0.0 for xi, _ in offsets)      # nobody's slot is ahead of the leader


def test_each_follower_watches_its_nearest_earlier_slots():
    formation = generate_formation(12, layout="grid", watch=2)
    names = [q.name for q in formation.quads]
    offsets = {q.name: q.offset for q in formation.quads}
    for i, quad in enumerate(formation.quads):
        earlier = names[:i]
        assert len(quad.watches) == min(2, i) and set(quad.watches) <= set(earlier)
        if quad.watches:     # no unwatched earlier slot is nearer than a watched one
            farthest = max(math.dist(offsets[quad.name], offsets[w]) for w in quad.watches)
            others = [math.dist(offsets[quad.name], offsets[e]) for e in earlier if e not in quad.watches]
            assert all(d >= farthest for d in others)


def test_start_positions_on_the_slots_or_mirrored_through_the_leader():
    on = generate_formation(6, layout="vee", start="slots")
    mirrored = generate_formation(6, layout="vee", start="mirrored")
    leader = np.array(on.quads[0].initial_position)
    assert np.allclose(mirrored.quads[0].initial_position, leader)
    for a, b in zip(on.quads[1:], mirrored.quads[1:]):
        # reflections through the leader's start: same distance, opposite side
        assert np.allclose(np.array(a.initial_position) - leader, leader - np.array(b.initial_position))
        assert math.dist(a.initial_position, leader) == pytest.approx(math.hypot(*a.offset))


@pytest.mark.parametrize("kwargs, message", [
    (dict(n_quads=0), "at least one quad"), (dict(n_quads=4, spacing=0.0), "spacing"),
    (dict(n_quads=4, layout="spiral"), "unknown layout"), (dict(n_quads=4, start="random"), "unknown start"),
    (dict(n_quads=4, watch=SUPERVISOR_NEIGHBOUR_SLOTS + 1), "neighbour slots")])
def test_bad_requests_are_refused_naming_the_argument(kwargs, message):
    with pytest.raises(ValueError, match=message):
        generate_formation(**kwargs)


def test_the_command_writes_a_folder_that_the_master_runs(artefacts, tmp_path, capsys):
    out = tmp_path / "vee5"
    assert main(["formation", "--quads", "5", "--layout", "vee", "--out", str(out)]) == 0
    assert (out / SSD_NAME).exists() and "vee5: 5 quads, 20 components" in capsys.readouterr().out
    ssp = pack_ssp(out, artefacts["QuadPlant.fmu"].parent, tmp_path / "vee5.ssp")
    on = read_parameter_set(ssp, "example2")
    off = read_parameter_set(ssp, "example1")
    assert on["follower4_supervisor.enabled"] is True and off["follower4_supervisor.enabled"] is False
    assert on["follower4_supervisor.d_star"] == 1.5                 # the paper's constants
    result = simulate(ssp, parameter_set="example2", stop_time=0.5, outputs=["*_plant.x"])
    assert len(result.dtype.names) == 6 and np.isfinite(result["follower4_plant.x"]).all()
    # a rerun replaces the folder as a whole; a bad request is one line and exit 2, writing nothing
    assert main(["formation", "--quads", "3", "--out", str(out)]) == 0
    assert not (out / "resources" / "example1" / "follower4_plant.ssv").exists()
    assert main(["formation", "--quads", "3", "--watch", "7", "--out", str(tmp_path / "bad")]) == 2
    assert "watch = 7" in capsys.readouterr().err and not (tmp_path / "bad").exists()


def _tree(folder):
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def _one_line_refusal(capsys, folder):
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and f"output folder {folder}" in err and "refusing to replace it" in err, err
    return err


def test_the_command_never_replaces_a_folder_it_did_not_write(tmp_path, capsys):
    """``quadfmi formation --quads 12 --out ssp/arrowhead`` replaced the committed sources (its
    cbf set gone, 80 files added), exit 0; here on a copy of them: refused, one line, untouched."""
    from quadfmi.paths import PROJECT_DIR

    committed = tmp_path / "arrowhead"
    shutil.copytree(PROJECT_DIR / "ssp" / "arrowhead", committed)
    before = _tree(committed)
    assert main(["formation", "--quads", "12", "--out", str(committed)]) == 2
    assert "(no formation.json)" in _one_line_refusal(capsys, committed)
    assert _tree(committed) == before and sorted(p.name for p in tmp_path.iterdir()) == ["arrowhead"]


@pytest.mark.parametrize("change, named", [
    (lambda out: (out / "notes.txt").write_text("mine"), "notes.txt"),
    (lambda out: (out / SSD_NAME).write_text((out / SSD_NAME).read_text().replace("grid3", "mine")), SSD_NAME),
    (lambda out: (out / "resources" / "example1" / "leader_plant.ssv").unlink(), "leader_plant.ssv"),
])
def test_a_folder_it_wrote_is_replaced_only_while_nobody_changed_it(tmp_path, capsys, change, named):
    out = tmp_path / "grid3"
    assert main(["formation", "--quads", "3", "--out", str(out)]) == 0
    assert main(["formation", "--quads", "3", "--spacing", "3", "--out", str(out)]) == 0   # its own: replaced
    assert json.loads((out / "formation.json").read_text())["spacing"] == 3.0
    capsys.readouterr()
    change(out)
    before = _tree(out)
    assert main(["formation", "--quads", "4", "--out", str(out)]) == 2
    assert named in _one_line_refusal(capsys, out)
    assert _tree(out) == before


def test_a_yielding_leader_takes_its_share_and_its_followers_the_rest():
    """``leader_share``: the leader watches its nearest slots in set ``cbf`` with that share of
    each pair's deficit, the followers the complement towards it and 1/2 among themselves;
    without it the leader's slots are off and its followers take the whole deficit (1)."""
    from quadfmi.ssp.formations import ParameterSet
    from quadfmi.ssp.writer import component_parameters

    def supervisor(formation, quad):
        q = next(q for q in formation.quads if q.name == quad)
        values = component_parameters(formation, q, "supervisor", formation.parameter_sets[-1])
        return ({other: values[f"n{k}_share"] for k, other in enumerate(q.neighbours, start=1)},
                [values[f"n{k}_enabled"] for k in range(1, len(q.neighbours) + 1)])

    for share in (0.25, None):
        formation = generate_formation(4, start="swapped", barrier_watch=3, leader_share=share)
        assert formation.parameter_sets[-1].name == "cbf"
        leader, enabled = supervisor(formation, "leader")
        follower, _ = supervisor(formation, "follower1")
        if share is None:
            assert not any(enabled) and follower["leader"] == 1.0
        else:
            assert all(enabled) and set(leader.values()) == {0.25} and follower["leader"] == 0.75
        assert follower["follower2"] == follower["follower3"] == 0.5
    for bad in (0.0, 1.0, -0.1, 1.5):
        with pytest.raises(ValueError, match="leader_share"):
            ParameterSet("cbf", supervisor_enabled=True, method=1, leader_share=bad)


def test_a_generated_formation_runs_supervised_by_default(artefacts, tmp_path, capsys):
    """Its first set was ``example1`` (supervisors off): ``quadfmi run <formation>`` with its
    defaults gave 11 collisions without a word. The committed crossing keeps its order."""
    from quadfmi.ssp.formations import CROSSING
    from quadfmi.ssp.reader import choose_parameter_set, read_ssp

    assert [s.name for s in generate_formation(5).parameter_sets] == ["example2", "example1"]
    assert [s.name for s in generate_formation(4, barrier_watch=3).parameter_sets] == ["example2", "example1", "cbf"]
    assert [s.name for s in CROSSING.parameter_sets] == ["example1", "example2", "cbf"]
    out = tmp_path / "grid5"
    assert main(["formation", "--quads", "5", "--out", str(out)]) == 0
    assert "parameter sets example2, example1" in capsys.readouterr().out
    system = read_ssp(pack_ssp(out, artefacts["QuadPlant.fmu"].parent, tmp_path / "grid5.ssp"))
    first = choose_parameter_set(system.path, system.parameter_sets, None)
    assert first == "example2" and read_parameter_set(system, first)["follower4_supervisor.enabled"] is True


@pytest.mark.parametrize("argument, value, limit", [("--quads", "1001", "at most 1000"),
                                                     ("--spacing", "1e308", "at most 1000 m"),
                                                     ("--spacing", "inf", "at most 1000 m")])
def test_the_size_and_the_spacing_are_bounded_naming_the_limit(tmp_path, capsys, argument, value, limit):
    """``--quads 10000`` took 2 minutes and 2 GB; ``--spacing 1e308`` failed later as a NaN."""
    from quadfmi.ssp.formations import MAX_QUADS, MAX_SPACING

    out = tmp_path / "big"
    args = ["--quads", "3", argument, value] if argument == "--spacing" else [argument, value]
    assert main(["formation", *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and f"{argument[2:]} = " in err and limit in err, err
    assert not out.exists()
    assert len(generate_formation(3, spacing=MAX_SPACING).quads) == 3         # the limits themselves pass
    assert len(slot_offsets(MAX_QUADS)) == MAX_QUADS


def _short_run(artefacts, tmp_path, formation, parameter_set):
    from quadfmi.run import run_formation
    from quadfmi.ssp.writer import write_formation_folder

    source = write_formation_folder(formation, tmp_path / f"{formation.name}-{parameter_set}")
    ssp = pack_ssp(source, artefacts["QuadPlant.fmu"].parent, tmp_path / f"{formation.name}-{parameter_set}.ssp")
    return run_formation(ssp, parameter_set=parameter_set, stop_time=0.005, figures=False, report=False,
                         out_dir=tmp_path / f"out-{parameter_set}")


def test_the_summary_names_the_pairs_within_d_star_that_no_supervisor_watches(artefacts, tmp_path):
    """The arrowhead's geometry (a vee at unit spacing, on its slots): the leader pairs are 1.414 m
    apart, inside d* = 1.5 m, the followers' 2 m. Each follower watching its two nearest earlier
    slots watches every pair; watching none, or with the supervisors off, the two leader pairs
    are named (the followers' pair, outside d*, is not)."""
    from quadfmi.run import format_summary

    def named(summary):
        return {(p["a"], p["b"]) for p in summary["unwatched_close_pairs"]}

    leader_pairs = {("leader", "follower1"), ("leader", "follower2")}
    watching = generate_formation(3, "vee", 1.0, watch=2, start="slots", name="vee3")
    assert named(_short_run(artefacts, tmp_path, watching, "example2")) == set()
    off = _short_run(artefacts, tmp_path, watching, "example1")
    assert named(off) == leader_pairs
    assert all(abs(p["min_distance"] - math.sqrt(2)) < 0.01 and p["d_star"] == 1.5
               for p in off["unwatched_close_pairs"])
    assert "2 pairs came closer than d* with no supervisor watching (supervision is off in this set)" in format_summary(off)
    blind = generate_formation(3, "vee", 1.0, watch=0, start="slots", name="blind3")
    on = _short_run(artefacts, tmp_path, blind, "example2")
    assert named(on) == leader_pairs and "(no supervisor watches any pair)" in format_summary(on)
