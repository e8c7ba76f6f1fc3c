"""Stability under delay (``quadfmi stability --latency``, :mod:`quadfmi.analysis.delay`).

The margin is held against a co-simulated pair: two point-mass quads stepped at the
communication step, each commanding the project's own eqs. (23)-(25)
(:func:`quadfmi.laws.supervisor.avoidance_acceleration`) from its fresh state and the
neighbour's state as a radio of ``L`` steps delivers it (a delay line), the command held over the
step (zero-order hold) and integrated exactly; the same pair through the barrier filter
(:func:`quadfmi.laws.barrier.barrier_filter`).  Not the FMUs: at their 1 ms step the margin is
554 steps, and in the committed radio systems the paper's rule makes only one quad of a pair
manoeuvre (no finite margin, docs/stability.md), so a reciprocal pair under a large latency
would need a new system; this loop runs the same law in milliseconds.
"""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from quadfmi.analysis import delay
from quadfmi.laws.barrier import BarrierParameters, barrier_filter
from quadfmi.laws.supervisor import avoidance_acceleration

D_STAR, K1, K2 = 1.5, delay.PAPER_K1, delay.PAPER_K2


def pair_errors(latency: int, h: float, duration: float, e0: float = 0.1) -> np.ndarray:
    """``e_d = d* - ‖d‖`` per step of the reciprocal pair with the neighbour's state ``L`` steps old."""
    direction = np.array([1.0, 2.0, 0.5]) / math.sqrt(5.25)
    pos = [np.zeros(3), (D_STAR - e0) * direction]
    vel = [np.zeros(3), np.zeros(3)]
    history = [[np.concatenate([p, v]) for p, v in zip(pos, vel)]] * (latency + 1)
    out = []
    for _ in range(int(round(duration / h))):
        heard = history[-1 - latency]              # what each quad holds of the other
        acc = [np.array(avoidance_acceleration(pos[i], vel[i], (0.0, 0.0, 0.0), heard[1 - i], D_STAR, K1, K2))
               for i in (0, 1)]
        for i in (0, 1):
            pos[i] = pos[i] + vel[i] * h + 0.5 * acc[i] * h * h
            vel[i] = vel[i] + acc[i] * h
        history.append([np.concatenate([p, v]) for p, v in zip(pos, vel)])
        out.append(D_STAR - np.linalg.norm(pos[1] - pos[0]))
    return np.array(out)


def barrier_pair_errors(latency: int, h: float, duration: float, h0: float = 0.05, push: float = 1.0):
    """``s - (d_s + margin)`` per step of a reciprocal pair through the project's barrier filter.

    Each quad's nominal pushes it towards the other at ``push`` (so the constraint stays in force:
    the loop at its boundary), the other's nominal passed as ``a_d,j``; the right-hand rule off
    (``turn = 0``: it would turn the pair sideways, off the line-of-sight loop analysed).
    """
    barrier = BarrierParameters(turn=0.0)
    direction = np.array([1.0, 2.0, 0.5]) / math.sqrt(5.25)
    s_star = barrier.d_s + barrier.margin
    pos = [np.zeros(3), (s_star + h0) * direction]
    vel = [np.zeros(3), np.zeros(3)]
    history = [[np.concatenate([p, v]) for p, v in zip(pos, vel)]] * (latency + 1)
    out = []
    for _ in range(int(round(duration / h))):
        heard = history[-1 - latency]
        acc = []
        for i in (0, 1):
            d, e = pos[i] - heard[1 - i][:3], vel[i] - heard[1 - i][3:]
            u = d / np.linalg.norm(d)
            a, _active, _ = barrier_filter([tuple(d)], [tuple(e)], [tuple(push * u)], tuple(-push * u), [True], barrier)
            acc.append(np.array(a, dtype=float))
        for i in (0, 1):
            pos[i] = pos[i] + vel[i] * h + 0.5 * acc[i] * h * h
            vel[i] = vel[i] + acc[i] * h
        history.append([np.concatenate([p, v]) for p, v in zip(pos, vel)])
        out.append(np.linalg.norm(pos[1] - pos[0]) - s_star)
    return np.array(out)


def growth(errors: np.ndarray, h: float) -> float:
    """Peak ``|e_d|`` over the last quarter of the run over that of its second quarter."""
    n = len(errors) // 4
    return float(np.max(np.abs(errors[3 * n:])) / np.max(np.abs(errors[n:2 * n])))


def test_margin_holds_against_the_pair_step_by_step():
    """At h = 50 ms: L* = 10; the pair decays at L*, grows at L* + 1 (so z^-(L-1) fails)."""
    h = 0.05
    star = delay.largest_stable_latency(K1, K2, h)
    below, above = growth(pair_errors(star, h, 60.0), h), growth(pair_errors(star + 1, h, 60.0), h)
    assert below < 1.0 < above
    assert star == 10
    # the rates match the spectral radius of the z^-L loop
    for n, g in ((star, below), (star + 1, above)):
        rho = delay.spectral_radius(K1, K2, h, n)
        assert abs(math.log(g) / (0.5 * 60.0 / h) - math.log(rho)) < 0.3 * abs(math.log(rho))


def test_barrier_margin_holds_against_the_pair():
    """The barrier filter's reciprocal pair at h = 50 ms: L* = 42 (2.1 s) decays, 43 grows."""
    h = 0.05
    kp, kd = delay.loops()["barrier"]
    star = delay.largest_stable_latency(kp, kd, h)
    assert growth(barrier_pair_errors(star, h, 120.0), h) < 1.0 < growth(barrier_pair_errors(star + 1, h, 120.0), h)
    assert star == 42


@pytest.mark.parametrize("latency, grows", [(400, False), (700, True)])
def test_pair_at_the_committed_step(latency, grows):
    """At h = 1 ms (the SSDs' step): 0.4 s of delay decays, 0.7 s grows (margin 0.554 s)."""
    h = 1e-3
    assert delay.largest_stable_latency(K1, K2, h) == 554
    e = pair_errors(latency, h, 24.0)
    assert (growth(e, h) > 1.0) is grows
    assert (delay.spectral_radius(K1, K2, h, latency) >= 1.0) is grows


def test_eig_and_winding_agree():
    for kp, kd in delay.loops().values():
        for n in (1, 7, 60):
            assert delay.spectral_radius(kp, kd, 0.01, n, "eig") == pytest.approx(
                delay.spectral_radius(kp, kd, 0.01, n, "winding"), abs=1e-9)


def test_discrete_margin_beside_the_continuous_one():
    for kp, kd in delay.loops().values():
        cont = delay.continuous_margins(kp, kd)
        assert cont["pade_margin"] == pytest.approx(cont["delay_margin"], rel=1e-3)
        for h in (1e-3, 0.01, 0.05):
            star = delay.largest_stable_latency(kp, kd, h)
            # the hold delays both branches by about h/2 (measured: 1.1 h for (25), 2.3 h for the
            # barrier), and L* is whole
            assert cont["delay_margin"] - 3 * h < star * h <= cont["delay_margin"]
    k1, k2 = delay.loops()["evasive (25)"]
    assert delay.continuous_margins(k1, k2)["crossover"] == pytest.approx(math.sqrt(2 * K1), rel=1e-6)


@pytest.mark.parametrize("bad", [0, -1, 1.5])
def test_delay_line_refuses_what_is_not_a_whole_step(bad):
    with pytest.raises(ValueError, match="whole number"):
        delay.delay_line(bad, 1e-3)


def test_delay_line_is_z_to_the_minus_l():
    out = delay.delay_line(3, 0.1)
    response = [float((out.C @ np.linalg.matrix_power(out.A, k) @ out.B)[0, 0]) for k in range(6)]
    assert response == [0.0, 0.0, 1.0, 0.0, 0.0, 0.0]  # y[k] = u[k - 3]: impulse at k = 3 (C A^2 B)


def test_one_sided_rule_offset():
    assert delay.one_sided_offset(0.5, 20, 1e-3) == pytest.approx(0.01)


def _cli(*argv):
    return subprocess.run([sys.executable, "-W", "ignore", "-m", "quadfmi", "stability", *argv],
                          capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize("bad", ["0", "-1", "1.5", "1,,2", "x"])
def test_bad_latency_is_one_line_exit_2(bad):
    run = _cli("--latency", bad)
    assert run.returncode == 2
    assert len(run.stderr.strip().splitlines()) == 1 and "--latency" in run.stderr
    assert run.stdout == ""


def test_cli_prints_the_margins():
    run = _cli("--latency", "20,600")
    assert run.returncode == 1  # 600 steps: past the margin of (25)
    assert "largest stable L = 554 steps = 0.554 s" in run.stdout
    assert "largest stable L = 2212 steps = 2.212 s" in run.stdout
    assert "PM/w_c = 0.5555 s" in run.stdout and "L = 600 (0.6 s)" in run.stdout
    assert _cli("--latency", "20").returncode == 0


def test_a_reader_gone_away_ends_the_command_quietly():
    """``quadfmi stability --latency 20 | head -0``: the pipe's reader is gone before anything is
    written; the command stops with the status a shell gives SIGPIPE (141), no traceback."""
    process = subprocess.Popen([sys.executable, "-m", "quadfmi", "stability", "--latency", "20"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    process.stdout.close()
    stderr = process.stderr.read()
    assert process.wait(timeout=120) == 141, stderr
    assert "Traceback" not in stderr and "BrokenPipe" not in stderr, stderr


def test_cli_reads_the_supervisor_gains_of_an_ssp(tmp_path):
    """The radio arrowhead's barrier set: its supervisors' k1, k2, cbf_k0, cbf_k1 (as the defaults)."""
    import json
    from pathlib import Path

    ssp = Path(__file__).resolve().parents[1] / "ssp" / "arrowhead-radio"
    run = _cli(str(ssp), "--parameter-set", "cbf-100ms-burst30", "--latency", "100", "--json", "-")
    assert run.returncode == 0, run.stderr
    loops = json.loads(run.stdout)["delay"]["loops"]
    assert loops["evasive (25)"]["gains"] == [2.5, 0.8] and loops["barrier"]["gains"] == [0.5, 1.0]
    assert loops["barrier"]["largest_stable_latency"] == 2212
    assert _cli(str(ssp), "--parameter-set", "nope", "--latency", "1").returncode == 2
