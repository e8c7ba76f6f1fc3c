"""Closed loop of one quad through fmpy: QuadPlant.fmu + FormationReference.fmu + TrackingController.fmu.

The loop is the project's co-simulation semantics (Gauss-Seidel, reference -> controller ->
plant; the controller's command computed at ``t`` from the plant's outputs at ``t`` is held
over ``[t, t+h)``), driven directly here with batched calls.
"""

import math

import pytest

from quadfmi.fmu.controllers import FMUInstance
from quadfmi.laws import PathParameters, slot_reference, tracking_law

STATE = ["x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi", "p", "q", "r"]
REF = ["x_ref", "y_ref", "z_ref", "vx_ref", "vy_ref", "vz_ref", "ax_ref", "ay_ref", "az_ref",
       "jx_ref", "jy_ref", "jz_ref", "sx_ref", "sy_ref", "sz_ref"]
CMD = ["Ub", "Mx", "My", "Mz"]
ATT_D = ["phi_d", "theta_d", "psi_d"]
OFFSET = (-1.0, 1.0)                     # the paper's follower 1
START = (12.0, -1.0, -5.0)               # its slot at t = 0 is (9, -1, -5): 3 m off along x


def run(plant_fmu, fmus, h, T, start=START):
    plant = FMUInstance(plant_fmu, "plant", real=dict(x0=start[0], y0=start[1], z0=start[2]))
    ref = FMUInstance(fmus["FormationReference.fmu"], "ref", real=dict(offset_x=OFFSET[0], offset_y=OFFSET[1]))
    ctl = FMUInstance(fmus["TrackingController.fmu"], "ctl", initialize=False)
    try:
        pv = [plant.vr[n] for n in STATE]
        rv = [ref.vr[n] for n in REF]
        cin = [ctl.vr[n] for n in STATE + REF]
        cout = [ctl.vr[n] for n in CMD + ATT_D]
        pin = [plant.vr[n] for n in CMD]
        ctl.fmu.setReal(cin, plant.fmu.getReal(pv) + ref.fmu.getReal(rv))
        ctl.fmu.exitInitializationMode()
        rows = []
        n = round(T / h)
        for k in range(n + 1):
            t = k * h                                    # integer steps, no accumulated time
            ref.fmu.doStep(t, h)
            s, r = plant.fmu.getReal(pv), ref.fmu.getReal(rv)
            ctl.fmu.setReal(cin, s + r)
            ctl.fmu.doStep(t, h)
            c = ctl.fmu.getReal(cout)
            rows.append((t, s, r, c))
            if k < n:
                plant.fmu.setReal(pin, c[:4])
                plant.fmu.doStep(t, h)
        return rows
    finally:
        for inst in (plant, ref, ctl):
            inst.free()


@pytest.fixture(scope="module")
def fmus(controller_fmus, plant_fmu_only):
    return dict(controller_fmus, plant=plant_fmu_only)


def position_error(row):
    _, s, r, _ = row
    return math.dist(s[:3], r[:3])


def test_converges_to_the_moving_reference_from_3m(fmus):
    """The FMU loop converges, and it is the continuous-time closed loop up to O(h)."""
    from test_tracking import closed_loop

    T = 12.0
    rows = {h: run(fmus["plant"], fmus, h, T) for h in (2e-3, 1e-3)}
    errors = [position_error(r) for r in rows[1e-3]]
    assert errors[0] == pytest.approx(3.0, abs=1e-12)
    # the continuous-time loop (eq. 3 by RK4 with the law at every stage), 1 ms grid
    ref = lambda t: slot_reference(PathParameters(), t, *OFFSET)[:15]
    cont = closed_loop(list(START) + [0.0] * 9, ref, T, 1e-3)
    cont_err = [math.dist(s[:3], ref(t)[:3]) for t, s, _ in cont]
    # it converges exponentially (a factor ~6 per 2 s here): 3 m -> a few mm at 12 s
    assert cont_err[-1] < 1e-3 * cont_err[0]
    dev = {}
    for h, rr in rows.items():
        step = round(h / 1e-3)
        dev[h] = max(math.dist(r[1][:3], cont[k * step][1][:3]) for k, r in enumerate(rr))
    # the sampled loop (command held over [t, t+h)) deviates from it by O(h)
    assert 1.5 < dev[2e-3] / dev[1e-3] < 2.5, dev
    assert dev[1e-3] < 0.01 * 3.0, dev
    final = errors[-1]
    assert final < cont_err[-1] + dev[1e-3]
    assert max(errors[-1000:]) < 0.01
    # the thrust stays sane all along
    assert all(0.5 * 9.81 < r[3][0] < 2.0 * 9.81 for r in rows[1e-3])


def closed_form_mu(mu0, dmu0, t):
    """μ̈ = -5 μ - 5 μ̇ (D1 = D2 = 5 I): roots (-5 ± √5)/2."""
    l1, l2 = (-5 + math.sqrt(5)) / 2, (-5 - math.sqrt(5)) / 2
    A = (dmu0 - l2 * mu0) / (l1 - l2)
    return A * math.exp(l1 * t) + (mu0 - A) * math.exp(l2 * t)


def mu_deviation(rows):
    """max over t and the three axes of |μ(t) - closed form from the same μ(0), μ̇(0)|."""
    _, s0, r0, _ = rows[0]
    law0 = tracking_law(s0, r0)
    mu0 = [s0[6] - law0.phi_d, s0[7] - law0.theta_d, s0[8] - law0.psi_d]
    dmu0 = [0.0 - law0.dphi_d, 0.0 - law0.dtheta_d, 0.0 - law0.dpsi_d]    # ξ̇(0) = L(ξ0) ω0 = 0
    worst = 0.0
    for t, s, _, c in rows:
        for i in range(3):
            worst = max(worst, abs((s[6 + i] - c[4 + i]) - closed_form_mu(mu0[i], dmu0[i], t)))
    return worst, max(map(abs, mu0))


def test_attitude_error_follows_eq_13_and_the_deviation_shrinks_with_the_step(fmus):
    devs = {}
    for h in (4e-3, 2e-3, 1e-3):
        devs[h], mu_scale = mu_deviation(run(fmus["plant"], fmus, h, 3.0))
    # sampled data: the torque is held over the step, so the deviation is first order in h
    assert devs[2e-3] < devs[4e-3] and devs[1e-3] < devs[2e-3]
    for coarse, fine in ((4e-3, 2e-3), (2e-3, 1e-3)):
        assert 1.5 < devs[coarse] / devs[fine] < 2.5, devs
    # and small against the attitude error itself (μ(0) ≈ 0.2 rad here)
    assert devs[1e-3] < 0.05 * mu_scale, (devs, mu_scale)
