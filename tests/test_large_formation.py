"""`quadfmi run` of a large formation: its recording defaults and its summary (real FMUs).

Above :data:`quadfmi.run.WIDE_RECORDING` outputs (100 quads, 40 with the radio) a run records by
default what the views need, in ``results.npy``; up to it, every output as CSV; the user's choice
wins either way.
"""

from __future__ import annotations

import fnmatch
import json

import numpy as np
import pytest

from quadfmi.errors import SSPError
from quadfmi.master.results import load_npy
from quadfmi.master.plan import make_plan
from quadfmi.run import VIEW_OUTPUTS, WIDE_RECORDING, default_recording, format_summary, run_formation
from quadfmi.ssp.formations import generate_formation, with_radio
from quadfmi.ssp.reader import output_count, read_ssp
from quadfmi.ssp.writer import pack_ssp, write_formation_sources


#: the largest grids recorded whole by default, without and with the radio (77 outputs a quad;
#: the radios add 113 a quad in the interior of a grid, fewer at its edges)
AT_THE_SIZE = {False: 100, True: 40}


def archive(n_quads: int, artefacts, folder, radio: bool = False):
    formation = generate_formation(n_quads, layout="grid")
    formation = with_radio(formation) if radio else formation
    source = write_formation_sources(formation, folder / formation.name)
    return pack_ssp(source, artefacts["QuadPlant.fmu"].parent, folder / f"{formation.name}.ssp")


@pytest.fixture(scope="module")
def large(artefacts, tmp_path_factory):
    return archive(AT_THE_SIZE[False] + 1, artefacts, tmp_path_factory.mktemp("large"))


def test_the_recording_defaults_change_above_the_size(large, artefacts, tmp_path):
    """At the size every output as CSV, one quad more what the views need as .npy; what the
    user gives is kept at both."""
    at_size = read_ssp(archive(AT_THE_SIZE[False], artefacts, tmp_path))
    assert output_count(at_size) == WIDE_RECORDING and output_count(read_ssp(large)) == WIDE_RECORDING + 77

    def recording(system, outputs, results_format):
        plan = default_recording(make_plan(system, outputs=outputs, results_format=results_format))
        return (None if plan.outputs is None else list(plan.outputs)), plan.results_format

    assert recording(at_size, None, None) == (None, "csv")
    assert recording(at_size, ["*_plant.x"], "npy") == (["*_plant.x"], "npy")
    assert recording(at_size, "*_plant.x", None) == (["*_plant.x"], "csv")
    with pytest.raises(SSPError, match="results format 'txt': use one of csv, npy"):
        recording(at_size, None, "txt")
    above = read_ssp(large)
    assert recording(above, None, None) == (list(VIEW_OUTPUTS), "npy")
    assert recording(above, ["*"], "csv") == (["*"], "csv")
    assert recording(above, None, "csv") == (list(VIEW_OUTPUTS), "csv")
    # a quad whose controls figure is asked for: its supervisor's thrust and moments too
    plan = default_recording(make_plan(above), figures_for=["follower7"])
    assert list(plan.outputs) == [*VIEW_OUTPUTS, "follower7_supervisor.Ub", "follower7_supervisor.M[xyz]"]


def test_with_the_radio_the_size_is_its_outputs(artefacts, tmp_path):
    """A grid with the radio: every output as CSV at 40 quads, what the views need as .npy at 41
    (fewer quads than without it: the outputs are counted, not the quads)."""
    for n_quads, expected in ((AT_THE_SIZE[True], (None, "csv")), (AT_THE_SIZE[True] + 1, (list(VIEW_OUTPUTS), "npy"))):
        system = read_ssp(archive(n_quads, artefacts, tmp_path / str(n_quads), radio=True))
        assert (output_count(system) > WIDE_RECORDING) == (expected[1] == "npy")
        plan = default_recording(make_plan(system))
        assert ((None if plan.outputs is None else list(plan.outputs)), plan.results_format) == expected


def test_a_large_run_with_its_defaults(large, tmp_path):
    """101 quads, 5 steps with the defaults: results.npy with the quads' positions, attitudes,
    supervisor activity and references only, and the controls of the quad whose figure is asked
    for (``--figures-for``); the summary's pairs within reach."""
    out = tmp_path / "out"
    summary = run_formation(large, parameter_set="example2", stop_time=0.005, out_dir=out, figures=False,
                            report=False, figures_for=["follower3"])
    columns = load_npy(out / "results.npy").dtype.names
    assert sorted(c for c in columns if c.startswith("follower3_supervisor.")) == sorted(
        f"follower3_supervisor.{v}" for v in ("active", "Ub", "Mx", "My", "Mz"))
    columns = [c for c in columns if not c.startswith("follower3_supervisor.") or c.endswith(".active")]
    per_quad = [c for c in columns if c.startswith("follower7_")]
    assert sorted(per_quad) == sorted(f"follower7_{v}" for v in ("plant.x", "plant.y", "plant.z", "plant.phi",
                                                                  "plant.theta", "plant.psi", "supervisor.active",
                                                                  "reference.x_ref", "reference.y_ref",
                                                                  "reference.z_ref"))
    assert all(any(fnmatch.fnmatchcase(c, p) for p in VIEW_OUTPUTS) for c in columns[1:])
    assert len(columns) == 1 + 10 * (AT_THE_SIZE[False] + 1)
    written = json.loads((out / "summary.json").read_text())
    assert written["outputs"] == [*VIEW_OUTPUTS, "follower3_supervisor.Ub", "follower3_supervisor.M[xyz]"]
    assert written["results"] == "results.npy"
    near = written["pair_reach"]
    assert near["pairs"] == 101 * 100 // 2 and 0 < near["within_reach"] < near["pairs"]
    assert written["closest"]["min_distance"] == min(p["min_distance"] for p in written["pairs"])
    assert "recorded *_plant.[xyz]" in format_summary(summary)
    assert np.isfinite(written["closest"]["min_distance"])


@pytest.mark.parametrize("layout, n_quads", [("ring", 5), ("ring", 6), ("ring", 7), ("ring", 1000), ("disc", 2), ("disc", 7),
                                             ("disc", 50), ("disc", 1000)])
def test_ring_and_disc_slots_keep_the_spacing(layout, n_quads):
    """The leader at the centre; no two slots closer than the spacing, and (dense, not sparse)
    every follower's nearest follower at most 1.2 spacing away (on a disc every slot's nearest
    slot); from seven quads on the closest exactly the spacing."""
    from quadfmi.ssp.formations import slot_offsets

    slots = np.array(slot_offsets(n_quads, layout, spacing=2.0))
    assert len(slots) == n_quads and tuple(slots[0]) == (0.0, 0.0)
    distance = np.linalg.norm(slots[:, None] - slots[None, :], axis=2) + np.diag(np.full(n_quads, np.inf))
    assert distance.min() >= 2.0 * (1 - 1e-12)
    if n_quads >= 7:
        assert distance.min() == pytest.approx(2.0, rel=1e-12)
        dense = distance if layout == "disc" else distance[1:, 1:]
        assert dense.min(axis=1).max() <= 1.2 * 2.0
