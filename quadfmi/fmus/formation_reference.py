"""FormationReference.fmu: one slot of the virtual formation (eqs. 14-15) — a thin adapter over
:func:`quadfmi.laws.reference.slot_reference`.

Sampled data: after ``doStep(t, h)`` the outputs are the reference at ``t`` (held over
``[t, t+h)``); after initialization, at the start time.
"""

# The FMU's resources/ hold a copy of quadfmi/laws as quadfmi_laws and quadfmi/fmus/_base.py as
# quadfmi_fmubase (staged on sys.path for the build by quadfmi.controller_fmus), so the FMU
# needs nothing but the standard library of its host.
from quadfmi_laws.reference import PathParameters, check_path_parameters, slot_reference
from quadfmi_fmubase import FastSlave

OUTPUTS = (("x_ref", "m"), ("y_ref", "m"), ("z_ref", "m"),
           ("vx_ref", "m/s"), ("vy_ref", "m/s"), ("vz_ref", "m/s"),
           ("ax_ref", "m/s2"), ("ay_ref", "m/s2"), ("az_ref", "m/s2"),
           ("jx_ref", "m/s3"), ("jy_ref", "m/s3"), ("jz_ref", "m/s3"),
           ("sx_ref", "m/s4"), ("sy_ref", "m/s4"), ("sz_ref", "m/s4"),
           ("eta", "rad"))


class FormationReference(FastSlave):
    """Leader path (circle / straight line / figure-eight) and one slot's reference trajectory."""

    description = ("Virtual formation slot (Arogeti & Ailon eqs. 14-15): reference position and "
                   "derivatives to the 4th order, path heading eta")
    author = "quadfmi"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.integer_parameter("path", 0, "0 circle, 1 straight line, 2 figure-eight")
        self.real_parameter("center_x", 0.0, "m", "circle / figure-eight centre")
        self.real_parameter("center_y", 0.0, "m", "circle / figure-eight centre")
        self.real_parameter("radius", 10.0, "m", "circle radius / figure-eight half width")
        self.real_parameter("omega", 0.2, "rad/s", "angular rate of the path parameter")
        self.real_parameter("phase", 0.0, "rad", "path parameter at t = 0")
        self.real_parameter("altitude", -5.0, "m", "z of the path (NED: -5 is 5 m up)")
        self.real_parameter("start_x", 0.0, "m", "straight line: position at t = 0")
        self.real_parameter("start_y", 0.0, "m", "straight line: position at t = 0")
        self.real_parameter("speed_x", 1.0, "m/s", "straight line: velocity")
        self.real_parameter("speed_y", 0.0, "m/s", "straight line: velocity")
        self.real_parameter("offset_x", 0.0, "m", "slot offset xi_i along the path tangent")
        self.real_parameter("offset_y", 0.0, "m", "slot offset gamma_i, left of the tangent")
        self._out0 = len(self._v)
        for name, unit in OUTPUTS:
            self.real_output(name, unit)
        self._pp = None

    def configure(self):
        v = self._v
        pp = PathParameters(*v[0:11])
        errors = check_path_parameters(pp, v[11], v[12])
        self._pp = pp
        self._ox, self._oy = float(v[11]), float(v[12])
        return errors

    def update(self, t):
        o = self._out0
        self._v[o:o + 16] = slot_reference(self._pp, t, self._ox, self._oy)
