"""TrackingController.fmu: the flatness-based tracking controller (eqs. 8-12 / 16-20) — a thin
adapter over :func:`quadfmi.laws.tracking.tracking_law`.

Sampled data: ``doStep(t, h)`` reads the inputs at ``t`` and holds the command over ``[t, t+h)``;
the outputs are also computed at the end of initialization.
"""

# The FMU's resources/ hold a copy of quadfmi/laws as quadfmi_laws and quadfmi/fmus/_base.py as
# quadfmi_fmubase (staged on sys.path for the build by quadfmi.controller_fmus), so the FMU
# needs nothing but the standard library of its host.
from quadfmi_laws.params import GAIN_NAMES, check_tracking_parameters
from quadfmi_laws.tracking import tracking_values
from quadfmi_fmubase import STATE, FastSlave, declare_attitude_gains, declare_model

from operator import itemgetter

REFERENCE = (("x_ref", "m"), ("y_ref", "m"), ("z_ref", "m"),
             ("vx_ref", "m/s"), ("vy_ref", "m/s"), ("vz_ref", "m/s"),
             ("ax_ref", "m/s2"), ("ay_ref", "m/s2"), ("az_ref", "m/s2"),
             ("jx_ref", "m/s3"), ("jy_ref", "m/s3"), ("jz_ref", "m/s3"),
             ("sx_ref", "m/s4"), ("sy_ref", "m/s4"), ("sz_ref", "m/s4"))
GAIN_DEFAULTS = dict(a1=1.0, a2=1.0, b1=1.0, b2=1.0, c1=1.0, c2=1.0, alpha=1.0, beta=1.0,
                     gamma=1.0, delta=1.0, rho=2.0, eta=1.0)
GAIN_UNITS = dict(a1="m/s2", a2="m/s2", b1="m/s2", b2="m/s2", c1="m/s2", c2="m/s2",
                  alpha="1/m", beta="s/m", gamma="1/m", delta="s/m", rho="1/m", eta="s/m")
OUTPUTS = (("Ub", "N"), ("Mx", "N.m"), ("My", "N.m"), ("Mz", "N.m"),
           ("phi_d", "rad"), ("theta_d", "rad"), ("psi_d", "rad"),
           ("ad_x", "m/s2"), ("ad_y", "m/s2"), ("ad_z", "m/s2"),
           ("ad_dot_x", "m/s3"), ("ad_dot_y", "m/s3"), ("ad_dot_z", "m/s3"),
           ("ad_ddot_x", "m/s4"), ("ad_ddot_y", "m/s4"), ("ad_ddot_z", "m/s4"))
# TrackingOutput fields copied to the outputs, in the order of OUTPUTS
_PICK = itemgetter(0, 1, 2, 3, 4, 5, 6, 13, 14, 15, 16, 17, 18, 19, 20, 21)


class TrackingController(FastSlave):
    """Position loop (8)-(10) with the full altitude loop, attitude loop (11)-(12)."""

    description = ("Flatness-based tracking controller of Arogeti & Ailon, eqs. (8)-(12), with "
                   "exact attitude feedforward")
    author = "quadfmi"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name, unit in STATE:
            self.real_input(name, 0.0, unit)
        for name, unit in REFERENCE:
            self.real_input(name, 0.0, unit)
        self._in = (0, 27)
        self._g0 = len(self._v)
        for name in GAIN_NAMES:
            self.real_parameter(name, GAIN_DEFAULTS[name], GAIN_UNITS[name], "position-loop gain (eq. 8)")
        self._d0 = declare_attitude_gains(self)
        self._m0 = declare_model(self)
        self._out0 = len(self._v)
        for name, unit in OUTPUTS:
            self.real_output(name, unit)
        self._par = None

    def configure(self):
        v = self._v
        gains = tuple(float(x) for x in v[self._g0:self._g0 + 12])
        D1 = tuple(float(x) for x in v[self._d0:self._d0 + 9])
        D2 = tuple(float(x) for x in v[self._d0 + 9:self._d0 + 18])
        model = tuple(float(x) for x in v[self._m0:self._m0 + 5])
        self._par = (gains, D1, D2, model)
        return check_tracking_parameters(gains, D1, D2, model)

    def update(self, t):
        v = self._v
        gains, D1, D2, model = self._par
        o = self._out0
        v[o:o + 16] = _PICK(tracking_values(v[0:12], v[12:27], gains, D1, D2, model))
