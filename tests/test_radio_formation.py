"""Formations with a radio (ssp/arrowhead-radio, ssp/crossing-radio, ``quadfmi formation
--radio``): the wiring, the step order it gives the master, the links' parameter sets, and a
one-step radio against the direct wiring."""

import warnings
from dataclasses import replace

import numpy as np
import pytest
from fmpy import read_model_description

from quadfmi import crosscheck
from quadfmi.cli import main
from quadfmi.master import simulate
from quadfmi.master.ordering import feedthrough_outputs
from quadfmi.ssp.formations import (ARROWHEAD, CROSSING, FORMATIONS, RADIO_LINKS, RadioLink, latency_steps,
                                    with_radio)
from quadfmi.ssp.reader import read_parameter_set
from quadfmi.ssp.writer import SSD_NAME, formation_connections, pack_ssp, roles
from test_win64 import wine  # noqa: F401  (the fixture: a wine prefix of the module's own)

RADIO_FORMATIONS = [f for f in FORMATIONS if f.has_radio]
QUADS = [q.name for q in ARROWHEAD.quads]


def quad_of(component: str) -> str:
    return component.rpartition("_")[0]


def test_the_committed_radio_systems_are_the_arrowhead_and_the_crossing():
    assert [f.name for f in RADIO_FORMATIONS] == ["arrowhead-radio", "crossing-radio"]
    for formation in RADIO_FORMATIONS:
        assert [s.name for s in formation.parameter_sets] == [
            f"{base}-{link.name}" for base in ("example2", "cbf", "agecbf") for link in RADIO_LINKS]


@pytest.mark.parametrize("base", [ARROWHEAD, CROSSING], ids=lambda f: f.name)
def test_each_supervisor_hears_exactly_what_it_read_directly_through_its_radio(base):
    """The radio's inputs are the base system's neighbour connections into the supervisor (same
    sources, same names); the supervisor's neighbour inputs all come from its own radio: the held
    copies and each slot's age."""
    radio = with_radio(base)
    direct, heard = formation_connections(base), formation_connections(radio)
    for quad in base.quads:
        sup, rad = f"{quad.name}_supervisor", f"{quad.name}_radio"
        neighbour = lambda c: c[2] == sup and c[3].startswith("n") and quad_of(c[0]) != quad.name
        expected = {(a, av, bv) for a, av, b, bv in direct if neighbour((a, av, b, bv))}
        assert {(a, av, bv) for a, av, b, bv in heard if b == rad and av not in "xyz" or
                b == rad and quad_of(a) != quad.name} == expected
        into_supervisor = [(a, av, bv) for a, av, b, bv in heard if b == sup and quad_of(a) != quad.name]
        assert into_supervisor == []
        held = {(av, bv) for a, av, b, bv in heard if a == rad and b == sup}
        ages = {(f"n{slot}_age", f"n{slot}_age") for slot in range(1, len(quad.neighbours) + 1)}
        assert held == {(f"{bv}_held", bv) for _, _, bv in expected} | ages
        assert ("radio" in roles(radio, quad)) == bool(quad.neighbours)


def fresh_reads(artefacts, system: str, parameter_set: str):
    """The master's step order and the connections it reads fresh (a feedthrough output of a
    component earlier in the order)."""
    stats = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")           # the base systems' supervisor loop, cut
        simulate(artefacts[f"{system}.ssp"], parameter_set=parameter_set, stop_time=0.001, stats=stats)
    formation = next(f for f in FORMATIONS if f.name == system)
    fmus = artefacts["QuadPlant.fmu"].parent
    through = {fmu: feedthrough_outputs(read_model_description(str(fmus / fmu)))
               for quad in formation.quads for fmu in roles(formation, quad).values()}
    component_fmu = {f"{q.name}_{role}": fmu for q in formation.quads for role, fmu in roles(formation, q).items()}
    position = {name: k for k, name in enumerate(stats["order"])}
    fresh = [(a, b) for a, av, b, _ in formation_connections(formation)
             if av in through[component_fmu[a]] and position[a] < position[b]]
    return stats["order"], fresh


def longest_chain(order, fresh) -> int:
    """Components on the longest path of fresh reads (the step's Gauss-Seidel chain)."""
    length = {name: 1 for name in order}
    for name in order:
        for a, b in fresh:
            if a == name:
                length[b] = max(length[b], length[a] + 1)
    return max(length.values())


@pytest.mark.parametrize("system, parameter_set", [("arrowhead", "cbf"), ("crossing", "cbf")])
def test_with_the_radio_no_quad_reads_another_fresh(artefacts, system, parameter_set):
    """Directly wired, supervisors read other quads' supervisors and controllers fresh, and the
    step's chain runs through several quads (8 components in the arrowhead, 10 in the crossing);
    through the radio, the only fresh reads between quads end in a radio (whose outputs depend on
    no input within the step): the chain is one quad's reference, controller, supervisor and
    plant (its acceleration, an output with feedthrough), then a radio that hears it."""
    order, fresh = fresh_reads(artefacts, system, parameter_set)
    assert any(quad_of(a) != quad_of(b) and b.endswith("_supervisor") for a, b in fresh)
    assert longest_chain(order, fresh) > 5
    order, fresh = fresh_reads(artefacts, f"{system}-radio", f"{parameter_set}-ideal")
    across = [(a, b) for a, b in fresh if quad_of(a) != quad_of(b)]
    assert across and all(b.endswith("_radio") for _, b in across)
    assert all(not a.endswith("_radio") for a, _ in fresh)
    assert longest_chain(order, fresh) == 5


def test_the_link_sets_carry_latency_in_steps_and_the_loss(artefacts):
    """ideal 1 step, 20 ms 20 steps, 50 ms 50, 100 ms 100 at h = 1 ms; the bursty link's
    stationary loss is 30 %; each radio draws as its own receiver."""
    ssp = artefacts["crossing-radio.ssp"]
    for link, steps in zip(RADIO_LINKS, (1, 20, 50, 100)):
        values = read_parameter_set(ssp, f"cbf-{link.name}")
        assert values["follower1_radio.latency"] == steps
        assert {values[f"{q.name}_radio.receiver"] for q in CROSSING.quads} == {0, 1, 2, 3}
    assert RADIO_LINKS[2].loss_rate() == pytest.approx(0.1, abs=1e-15)
    assert RADIO_LINKS[3].loss_rate() == pytest.approx(0.3, abs=1e-15)


def test_a_link_must_be_whole_steps_and_a_formation_all_radio_or_none():
    """A latency or period that is not a whole number (>= 1) of steps is refused naming the link;
    whole ones convert exactly; a formation mixing sets with and without a radio is refused."""
    assert latency_steps(RadioLink("late", 0.100, period=0.010), 1e-3) == {"latency": 100, "period": 10}
    with pytest.raises(ValueError, match="radio link half: latency = 0.0015 s is not a whole number"):
        latency_steps(RadioLink("half", 0.0015), 1e-3)
    with pytest.raises(ValueError, match="radio link none: period = 0.0 s"):
        latency_steps(RadioLink("none", 0.001, period=0.0), 1e-3)
    radio = with_radio(ARROWHEAD)
    with pytest.raises(ValueError, match="either every parameter set has a radio link or none"):
        replace(radio, parameter_sets=radio.parameter_sets + ARROWHEAD.parameter_sets[:1])


def positions(result, quad):
    return np.stack([result[f"{quad}_plant.{a}"] for a in "xyz"], axis=1)


@pytest.mark.parametrize("base", ["example2", "cbf"])
def test_a_one_step_radio_departs_from_the_direct_run_only_by_the_delay(artefacts, base):
    """Over 5 s of the arrowhead: the runs through a radio of 1 step are bitwise the direct run
    until a supervisor first acts (before that no supervisor's output depends on its neighbours)
    and for the leader, which watches nobody. After it the delay tau = L h perturbs what the
    supervisors read by tau times its rate, a first-order perturbation: the departure is
    proportional to L, so that of L = 2 is twice that of L = 1 up to the O(tau^2) rest (here
    within 10 %)."""
    outputs = ["*_plant.[xyz]", "*_supervisor.active"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")           # the direct cbf system's supervisor loop, cut
        direct = simulate(artefacts["arrowhead.ssp"], parameter_set=base, stop_time=5.0, outputs=outputs)
    acting = np.zeros(len(direct), dtype=bool)
    for quad in QUADS:
        acting |= direct[f"{quad}_supervisor.active"] > 0
    first = int(np.argmax(acting))
    assert 0 < first < len(direct) - 1000
    departure = {}
    for latency in (1, 2):
        heard = simulate(artefacts["arrowhead-radio.ssp"], parameter_set=f"{base}-ideal", stop_time=5.0,
                         outputs=outputs, start_values={f"{q}_radio.latency": latency for q in QUADS[1:]})
        gap = {q: np.linalg.norm(positions(direct, q) - positions(heard, q), axis=1) for q in QUADS}
        assert np.all(gap["leader"] == 0.0)
        assert all(np.all(gap[q][:first] == 0.0) for q in QUADS)   # active at t_k: applied over [t_k - h, t_k)
        departure[latency] = max(gap[q].max() for q in QUADS)
    assert departure[1] > 0.0
    assert departure[2] / departure[1] == pytest.approx(2.0, rel=0.1)


def test_receivers_lose_their_own_packets(artefacts):
    """50 ms with 10 % loss, 0.5 s of the crossing: each receiving pair loses about 10 % of its
    packets (four standard deviations of the 450 it was sent), and not the same ones."""
    result = simulate(artefacts["crossing-radio.ssp"], parameter_set="example2-50ms-loss10", stop_time=0.5,
                      outputs=["*_radio.n1_arrived"])
    flags = np.array([result[f"{q.name}_radio.n1_arrived"] for q in CROSSING.quads])[:, 50:] > 0
    loss = 1.0 - flags.mean(axis=1)
    assert np.all(np.abs(loss - 0.1) <= 4.0 * np.sqrt(0.1 * 0.9 / flags.shape[1]))
    assert all((flags[0] != flags[k]).any() for k in range(1, len(flags)))


def test_the_formation_command_writes_a_radio_system(artefacts, tmp_path, capsys):
    """``quadfmi formation --radio``: a radio per quad that watches someone, the link sets, and
    the master runs it."""
    out = tmp_path / "grid4-radio"
    assert main(["formation", "--quads", "4", "--radio", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert (out / SSD_NAME).exists() and "grid4-radio: 4 quads, 19 components" in printed
    assert "example2-ideal, example2-20ms, example2-50ms-loss10, example2-100ms-burst30" in printed
    ssp = pack_ssp(out, artefacts["QuadPlant.fmu"].parent, tmp_path / "grid4-radio.ssp")
    result = simulate(ssp, parameter_set="example2-20ms", stop_time=0.1, outputs=["*_radio.n1_age"])
    assert len(result.dtype.names) == 4 and result["follower3_radio.n1_age"][-1] == pytest.approx(0.020)


def test_the_radio_replays_bitwise_on_linux64_and_win64(artefacts, wine, tmp_path):  # noqa: F811
    """Follower 2's radio over 1 s of the bursty 100 ms link, recorded by the master and replayed
    by the cross-check driver: the linux64 binary and the win64 one under wine give the master's
    outputs bit for bit (its draws are integer arithmetic, its sums IEEE additions)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        folders = crosscheck.record(artefacts["arrowhead-radio.ssp"], tmp_path / "record", quad="follower2",
                                    parameter_set="example2-100ms-burst30", stop_time=1.0)
    folder = folders["Radio"]
    header, reference = crosscheck.read_csv(folder / "Radio_ref.csv")
    arrived = reference[:, header.index("n1_arrived")]
    assert 0.0 < arrived[101:].mean() < 1.0                   # packets arrived and packets were lost
    for platform, options in (("linux64", {}), ("win64", {"wine_prefix": wine["WINEPREFIX"], "env": wine})):
        out = crosscheck.replay(folder, platform, tmp_path, **options)
        differences = crosscheck.compare(out, folder / "Radio_ref.csv")
        assert all(d == 0.0 for d in differences.values()), (platform, {k: v for k, v in differences.items() if v})
