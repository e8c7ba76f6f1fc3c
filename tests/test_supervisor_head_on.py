"""Two quads on a head-on course, through fmpy: plant, reference, controller and supervisor FMUs each.

Quad 1 flies +x along y = 0, quad 2 flies -x along y = 0.2 m at 0.5 m/s each (the references
pass 0.2 m apart at t = 4 s); quad 2, the higher index, carries the supervisor with quad 1 as
its neighbour 1 (neighbour 2 disabled), as in the paper's Example 2; in a third run both evade
(the paper's remark).  Both start on their references.

"Collide" is measured against the plant's geometry: with the arm length ``l = 0.2 m`` two quads
whose centres come closer than ``2 l`` touch.  The separation the paper's gains (``k1 = 2.5``,
``k2 = 0.8``, ``d* = 1.5``) achieve depends on the closing speed: the line-of-sight law starts
braking at ``‖d‖ = d*`` and the attitude loop (poles -1.38, -3.62) lags the commanded
acceleration; at 1 m/s closing speed it keeps about 0.8 m (0.3 m at 2 m/s).
"""

import math

import pytest

from quadfmi.fmu.controllers import FMUInstance

STATE = ["x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi", "p", "q", "r"]
REF = ["x_ref", "y_ref", "z_ref", "vx_ref", "vy_ref", "vz_ref", "ax_ref", "ay_ref", "az_ref",
       "jx_ref", "jy_ref", "jz_ref", "sx_ref", "sy_ref", "sz_ref"]
CMD = ["Ub", "Mx", "My", "Mz"]
AD = ["ad_x", "ad_y", "ad_z", "ad_dot_x", "ad_dot_y", "ad_dot_z", "ad_ddot_x", "ad_ddot_y", "ad_ddot_z"]
SPEED, LATERAL, START = 0.5, 0.2, 2.0
TOUCH = 2 * 0.2          # 2 l: arm tips touch


class Quad:
    def __init__(self, fmus, name, start, speed, supervised):
        line = dict(start_x=start[0], start_y=start[1], speed_x=speed, speed_y=0.0)
        self.plant = FMUInstance(fmus["plant"], f"{name}_plant",
                                 real=dict(x0=start[0], y0=start[1], z0=-5.0, vx0=speed))
        self.ref = FMUInstance(fmus["FormationReference.fmu"], f"{name}_ref", integer=dict(path=1), real=line)
        self.ctl = FMUInstance(fmus["TrackingController.fmu"], f"{name}_ctl", initialize=False)
        self.sup = FMUInstance(fmus["CollisionSupervisor.fmu"], f"{name}_sup", initialize=False,
                               boolean=dict(enabled=supervised, n2_enabled=False))
        self.pv = [self.plant.vr[n] for n in STATE + ["ax", "ay", "az"]]
        self.rv = [self.ref.vr[n] for n in REF]
        self.cin = [self.ctl.vr[n] for n in STATE + REF]
        self.cout = [self.ctl.vr[n] for n in CMD + AD]
        self.sin = [self.sup.vr[n] for n in STATE + [c + "_cmd" for c in CMD] + AD] + \
            [self.sup.vr["n1_" + n] for n in ("x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az")]
        self.sout = [self.sup.vr[n] for n in CMD]
        self.active = self.sup.vr["active"]
        self.pin = [self.plant.vr[n] for n in CMD]

    def outputs(self):
        return self.plant.fmu.getReal(self.pv)

    def controllers(self, t, h, own, other, init=False):
        """reference -> controller -> supervisor, at t (Gauss-Seidel); returns the plant command.

        Every FMU steps at every t = k h from its own time, as a master steps them (the native
        FMUs refuse a communication point that is not their time); at t = 0 the step after
        initialization recomputes the outputs of initialization from the same inputs."""
        self.ref.fmu.doStep(t, h)
        self.ctl.fmu.setReal(self.cin, own[:12] + self.ref.fmu.getReal(self.rv))
        if init:
            self.ctl.fmu.exitInitializationMode()
        self.ctl.fmu.doStep(t, h)
        c = self.ctl.fmu.getReal(self.cout)
        self.sup.fmu.setReal(self.sin, own[:12] + c + other[:6] + other[12:15])
        if init:
            self.sup.fmu.exitInitializationMode()
        self.sup.fmu.doStep(t, h)
        return self.sup.fmu.getReal(self.sout), self.sup.fmu.getBoolean([self.active])[0]

    def free(self):
        for inst in (self.plant, self.ref, self.ctl, self.sup):
            inst.free()


def head_on(fmus, supervised, both=False, h=2e-3, T=10.0):
    q1 = Quad(fmus, "q1", (-START, 0.0), SPEED, both)
    q2 = Quad(fmus, "q2", (START, LATERAL), -SPEED, supervised)
    try:
        dmin, active_steps, out = math.inf, 0, []
        n = round(T / h)
        for k in range(n + 1):
            t = k * h
            o1, o2 = q1.outputs(), q2.outputs()
            dmin = min(dmin, math.dist(o1[:3], o2[:3]))
            c1, _ = q1.controllers(t, h, o1, o2, init=(k == 0))
            c2, act = q2.controllers(t, h, o2, o1, init=(k == 0))
            active_steps += act
            out.append((t, o2))
            if k < n:
                q1.plant.fmu.setReal(q1.pin, c1)
                q2.plant.fmu.setReal(q2.pin, c2)
                q1.plant.fmu.doStep(t, h)
                q2.plant.fmu.doStep(t, h)
        return dmin, active_steps * h, out
    finally:
        q1.free()
        q2.free()


@pytest.fixture(scope="module")
def fmus(controller_fmus, plant_fmu_only):
    return dict(controller_fmus, plant=plant_fmu_only)


def test_head_on_collides_without_and_stays_apart_with_the_supervisor(fmus):
    d_without, active_without, _ = head_on(fmus, supervised=False)
    d_with, active_with, traj = head_on(fmus, supervised=True)
    d_both, _, _ = head_on(fmus, supervised=True, both=True)
    assert active_without == 0.0
    # without: the references pass 0.2 m apart, and so do the quads (tracking errors ~ mm)
    assert d_without == pytest.approx(LATERAL, abs=0.01)
    assert d_without < TOUCH
    # with: the evasion keeps them apart; both evading keeps them further apart
    assert active_with > 0.0
    assert d_with > TOUCH
    assert d_both > d_with
    # quad 2 is pushed back ~3 m along the line of sight and returns towards its slot afterwards
    dev = [math.hypot(o[0] - (START - SPEED * t), o[1] - LATERAL) for t, o in traj]
    assert dev[-1] < 0.5 * max(dev) and dev[-1] < dev[-500] < dev[-1000]
