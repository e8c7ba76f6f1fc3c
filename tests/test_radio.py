"""Radio.fmu by value (fmu_src/radio_model.cpp, docs/radio.md): the delay, the losses, the seed,
the range, the noise, the FMU state and the parameter rules, through fmpy on the built FMU."""

import math

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException

from quadfmi.fmu.controllers import FMUInstance
from quadfmi.fmu.radio import SIGNALS
from quadfmi.laws.interfaces import K
from quadfmi.master.ordering import feedthrough_outputs

H = 1e-3
NAMES = [name for name, _ in SIGNALS]


def broadcast(k: int) -> dict[str, float]:
    """The inputs at step k: every signal of every slot a different function of k; the receiver
    at the origin, each sender within 10 m of it."""
    values = {"x": 0.0, "y": 0.0, "z": 0.0}
    for slot in range(1, K + 1):
        for j, name in enumerate(NAMES):
            values[f"n{slot}_{name}"] = math.sin(0.01 * k * (slot + 1) + j) + (slot if name == "x" else 0.0)
    return values


class Link:
    """One Radio instance over fmpy, stepped with :func:`broadcast` (or ``inputs``)."""

    def __init__(self, fmu, parameters=None, name="radio", inputs=broadcast):
        parameters = {"latency": 1, **(parameters or {})}
        integers = {k: v for k, v in parameters.items() if k in ("latency", "period", "seed", "receiver")}
        reals = {k: v for k, v in parameters.items() if k not in integers}
        self.inputs = inputs
        self.instance = FMUInstance(fmu, name, initialize=False, integer=integers, real=reals)
        self.instance.set(real=inputs(0))
        self.instance.fmu.exitInitializationMode()
        self.held = [f"n{s}_{n}_held" for s in range(1, K + 1) for n in NAMES]
        self.ages = [f"n{s}_age" for s in range(1, K + 1)]
        self.arrived_vr = [self.instance.vr[f"n{s}_arrived"] for s in range(1, K + 1)]
        self.k = 0

    def step(self, n: int):
        """n steps; per step the held copies (n, K, signals), the ages (n, K) and arrivals (n, K)."""
        held, ages, arrived = [], [], []
        fmu = self.instance.fmu
        for _ in range(n):
            if self.k:
                self.instance.set(real=self.inputs(self.k))
            fmu.doStep(self.k * H, H)
            self.k += 1
            held.append(self.instance.get(self.held))
            ages.append(self.instance.get(self.ages))
            arrived.append(fmu.getBoolean(self.arrived_vr))
        return (np.array(held).reshape(n, K, len(NAMES)), np.array(ages), np.array(arrived, dtype=bool))

    def arrivals(self, n: int) -> np.ndarray:
        """n steps with the inputs held; per step whether a packet arrived, (n, K)."""
        fmu, arrived = self.instance.fmu, []
        for _ in range(n):
            fmu.doStep(self.k * H, H)
            self.k += 1
            arrived.append(fmu.getBoolean(self.arrived_vr))
        return np.array(arrived, dtype=bool)

    def free(self):
        self.instance.free()


def sent(k: int) -> np.ndarray:
    values = broadcast(k)
    return np.array([[values[f"n{s}_{n}"] for n in NAMES] for s in range(1, K + 1)])


@pytest.mark.parametrize("version", [2, 3])
def test_no_output_has_direct_feedthrough(radio_fmus, version):
    """Every output declares empty dependencies, so the master orders nothing after a radio's inputs."""
    md = read_model_description(str(radio_fmus[version]))
    assert len(md.outputs) == K * (len(NAMES) + 2)
    assert all(unknown.dependencies == [] for unknown in md.outputs)
    assert feedthrough_outputs(md) == set()


@pytest.mark.parametrize("latency", [1, 3, 20])
def test_a_loss_free_link_delays_by_exactly_the_latency(radio_fmus, latency):
    """With no loss, after step k the held copy is the broadcast of step k + 1 - L, bit for bit,
    with age L h; before the first packet arrives it is the copy of the start time."""
    link = Link(radio_fmus[2], {"latency": latency})
    held, ages, arrived = link.step(60)
    link.free()
    for k in range(60):
        origin = k + 1 - latency
        np.testing.assert_array_equal(held[k], sent(max(origin, 0)))
        assert np.all(arrived[k] == (origin >= 0))
        np.testing.assert_allclose(ages[k], (k + 1 - max(origin, 0)) * H, rtol=0, atol=1e-15)


def loss_fraction(fmu, parameters, steps, seed=1, receiver=0):
    link = Link(fmu, {"seed": seed, "receiver": receiver, **parameters})
    arrived = link.arrivals(steps)
    link.free()
    return arrived, 1.0 - arrived.mean()


def test_independent_losses_fall_inside_the_binomial_interval(radio_fmus):
    """Loss 10 % in the good state, no bursts: 5 slots x 4000 packets lose 10 % within four
    standard deviations of the binomial count (sqrt(p (1 - p) / N) = 0.21 %)."""
    p, steps = 0.1, 4000
    arrived, measured = loss_fraction(radio_fmus[2], {"loss_good": p, "p_good_bad": 0.0}, steps)
    n = arrived.size
    assert abs(measured - p) <= 4.0 * math.sqrt(p * (1 - p) / n)


def test_bursty_losses_have_the_chain_s_rate_and_burst_length(radio_fmus):
    """A Gilbert-Elliott channel that loses every packet in its bad state: the loss rate is the
    bad state's stationary share pi = p_gb / (p_gb + p_bg), within four standard deviations of
    the mean of a two-state chain (variance pi (1 - pi) (1 + lambda) / ((1 - lambda) N), lambda =
    1 - p_gb - p_bg), and a burst lasts 1 / p_bg packets on average."""
    p_bg, pi, steps = 0.1, 0.3, 20000
    p_gb = pi * p_bg / (1 - pi)
    arrived, measured = loss_fraction(radio_fmus[2], {"p_good_bad": p_gb, "p_bad_good": p_bg,
                                                      "loss_good": 0.0, "loss_bad": 1.0}, steps)
    lam = 1 - p_gb - p_bg
    assert abs(measured - pi) <= 4.0 * math.sqrt(pi * (1 - pi) * (1 + lam) / ((1 - lam) * arrived.size))
    lost = ~arrived[1:]                                     # step 0 delivers the packet of step 0
    starts = (lost[1:] & ~lost[:-1]).sum()
    bursts = lost.sum() / starts
    # the burst length is geometric (mean 1/p_bg, std sqrt(1 - p_bg)/p_bg); ~ pi N p_bg bursts
    assert abs(bursts - 1 / p_bg) <= 4.0 * math.sqrt(1 - p_bg) / p_bg / math.sqrt(starts)


def test_the_seed_makes_the_run(radio_fmus):
    """The same seed and receiver give bitwise the same held copies; another seed or another
    receiver other losses, each slot its own."""
    parameters = {"loss_good": 0.3, "noise_position": 0.1, "noise_velocity": 0.05}
    runs = {}
    for key in ((1, 0), (1, 0), (2, 0), (1, 1)):
        link = Link(radio_fmus[2], {"seed": key[0], "receiver": key[1], **parameters})
        runs.setdefault(key, []).append(link.step(500))
        link.free()
    (first, again), other_seed, other_receiver = runs[(1, 0)], runs[(2, 0)][0], runs[(1, 1)][0]
    for a, b in zip(first, again):
        assert a.tobytes() == b.tobytes()
    for other in (other_seed, other_receiver):
        assert (other[2] != first[2]).mean() > 0.2            # 2 p (1 - p) = 0.42 of the packets differ
    assert all((first[2][:, 0] != first[2][:, s]).any() for s in range(1, K))


def test_nothing_arrives_beyond_the_range(radio_fmus):
    """A sender moving away from 5 to 15 m: with a 10 m range, packets arrive exactly while the
    sender was within 10 m when it broadcast them (L steps earlier)."""
    latency, steps, speed = 5, 1000, 10.0                      # 10 m/s: 1 cm per step

    def receding(k):
        values = broadcast(k)
        values["n1_x"], values["n1_y"], values["n1_z"] = 5.0 + speed * k * H, 0.0, 0.0
        return values

    link = Link(radio_fmus[2], {"latency": latency, "range": 10.0}, inputs=receding)
    held, _, arrived = link.step(steps)
    link.free()
    origin = np.arange(steps) + 1 - latency
    within = 5.0 + speed * origin * H <= 10.0
    np.testing.assert_array_equal(arrived[:, 0], within & (origin >= 0))
    assert held[:, 0, 0].max() <= 10.0


def test_noise_has_the_set_deviation(radio_fmus):
    """Position and velocity noise: the sample deviation of 5 slots x 3 axes x 2000 packets is
    sigma within 4 standard errors (sigma / sqrt(2 N)); the other signals are exact."""
    sigma_p, sigma_v, steps = 0.2, 0.05, 2000
    link = Link(radio_fmus[2], {"noise_position": sigma_p, "noise_velocity": sigma_v})
    held, _, _ = link.step(steps)
    link.free()
    truth = np.array([sent(k) for k in range(steps)])
    error = held - truth
    for columns, sigma in ((slice(0, 3), sigma_p), (slice(3, 6), sigma_v)):
        e = error[:, :, columns].ravel()
        assert abs(e.mean()) <= 4.0 * sigma / math.sqrt(e.size)
        assert abs(e.std() - sigma) <= 4.0 * sigma / math.sqrt(2 * e.size)
    assert np.all(error[:, :, 6:] == 0.0)


@pytest.mark.parametrize("version", [2, 3])
def test_fmu_state_restores_bitwise(radio_fmus, version, tmp_path):
    """Save the state, step 200 times, restore it, step again: bitwise the same outputs (the
    ring buffer, the channel state and the step count are all in the state)."""
    from fmpy import extract
    from fmpy.fmi3 import FMU3Slave

    parameters = {"latency": 7, "period": 2, "loss_good": 0.2, "p_good_bad": 0.05, "p_bad_good": 0.2,
                  "noise_position": 0.1, "seed": 3}
    if version == 2:
        link = Link(radio_fmus[2], parameters)
        link.step(50)
        fmu = link.instance.fmu
        state = fmu.getFMUstate()
        first = link.step(200)
        fmu.setFMUstate(state)
        link.k -= 200
        second = link.step(200)
        fmu.freeFMUstate(state)
        link.free()
    else:
        md = read_model_description(str(radio_fmus[3]))
        vr = {v.name: v.valueReference for v in md.modelVariables}
        fmu = FMU3Slave(guid=md.guid, unzipDirectory=extract(str(radio_fmus[3]), str(tmp_path / "radio3")),
                        modelIdentifier="Radio", instanceName="radio3")
        fmu.instantiate()
        fmu.enterInitializationMode()
        fmu.setInt32([vr[k] for k in ("latency", "period", "seed")], [7, 2, 3])
        reals = {k: v for k, v in parameters.items() if k not in ("latency", "period", "seed")}
        fmu.setFloat64([vr[k] for k in reals], list(reals.values()))
        fmu.exitInitializationMode()
        outputs = [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Float64"]

        def run(k0):
            out = []
            for k in range(k0, k0 + 200):
                values = broadcast(k)
                fmu.setFloat64([vr[n] for n in values], list(values.values()))
                fmu.doStep(k * H, H)
                out.append(fmu.getFloat64(outputs))
            return np.array(out)

        run(0)
        state = fmu.getFMUState()
        first = (run(200),)
        fmu.setFMUState(state)
        second = (run(200),)
        fmu.freeFMUState(state)
        fmu.terminate()
        fmu.freeInstance()
    for a, b in zip(first, second):
        assert a.tobytes() == b.tobytes()
    assert not np.array_equal(first[0][0], first[0][-1])      # the run did move on


@pytest.mark.parametrize("name, value, rule", [
    ("latency", 0, "a whole number of steps in [1, 500]"), ("latency", 501, "in [1, 500]"),
    ("period", 0, ">= 1"), ("loss_good", 1.5, "in [0, 1]"), ("p_bad_good", -0.1, "in [0, 1]"),
    ("noise_velocity", -0.01, ">= 0"), ("range", 0.0, "> 0"), ("receiver", -1, ">= 0")])
def test_bad_parameters_are_refused_with_a_message(radio_fmus, name, value, rule):
    """fmi2ExitInitializationMode refuses a parameter out of its rule, naming it and the rule."""
    integers = {"latency", "period", "receiver"}
    instance = FMUInstance(radio_fmus[2], "bad", initialize=False,
                           integer={name: value} if name in integers else None,
                           real=None if name in integers else {name: value})
    with pytest.raises(FMICallException):
        instance.fmu.exitInitializationMode()
    text = " ".join(m for _, _, m in instance.messages)
    instance.release()
    assert f"{name} = " in text and rule in text, text
