"""CollisionSupervisor.fmu: the collision-avoidance law (eqs. 21-26) — a thin adapter over
:func:`quadfmi.laws.supervisor.supervisor_law`.

``K`` neighbour slots (module constant); inactive, the tracking command passes through bitwise
unchanged.  Sampled data like the controller.
"""

# The FMU's resources/ hold a copy of quadfmi/laws as quadfmi_laws and quadfmi/fmus/_base.py as
# quadfmi_fmubase (staged on sys.path for the build by quadfmi.controller_fmus), so the FMU
# needs nothing but the standard library of its host.
from quadfmi_laws.params import check_supervisor_parameters
from quadfmi_laws.supervisor import supervisor_values
from quadfmi_fmubase import STATE, FastSlave, declare_attitude_gains, declare_model

from operator import itemgetter

#: number of neighbour slots, fixed at build time
K = 2
# SupervisorOutput fields -> Ub, Mx, My, Mz, distance, a_cmd_x, a_cmd_y, a_cmd_z, active
_PICK = itemgetter(2, 3, 4, 5, 1, 6, 7, 8, 0)

COMMAND = (("Ub_cmd", "N"), ("Mx_cmd", "N.m"), ("My_cmd", "N.m"), ("Mz_cmd", "N.m"))
DESIRED = (("ad_x", "m/s2"), ("ad_y", "m/s2"), ("ad_z", "m/s2"),
           ("ad_dot_x", "m/s3"), ("ad_dot_y", "m/s3"), ("ad_dot_z", "m/s3"),
           ("ad_ddot_x", "m/s4"), ("ad_ddot_y", "m/s4"), ("ad_ddot_z", "m/s4"))
NEIGHBOUR = (("x", "m"), ("y", "m"), ("z", "m"), ("vx", "m/s"), ("vy", "m/s"), ("vz", "m/s"),
             ("ax", "m/s2"), ("ay", "m/s2"), ("az", "m/s2"))


class CollisionSupervisor(FastSlave):
    """Watches K neighbours; when one is closer than d_star replaces the command by the evasive one."""

    description = ("Collision supervisor of Arogeti & Ailon, eqs. (21)-(26), with %d neighbour "
                   "slots" % K)
    author = "quadfmi"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name, unit in STATE:
            self.real_input(name, 0.0, unit)
        for name, unit in COMMAND:
            self.real_input(name, 0.0, unit)
        for name, unit in DESIRED:
            self.real_input(name, 0.0, unit)
        self._nb0 = len(self._v)
        for k in range(1, K + 1):
            for name, unit in NEIGHBOUR:
                self.real_input(f"n{k}_{name}", 0.0, unit, f"neighbour {k}: {name}")
        self._en = self.boolean_parameter("enabled", True, "supervisor enabled")
        self._nen = [self.boolean_parameter(f"n{k}_enabled", True, f"neighbour slot {k} in use")
                     for k in range(1, K + 1)]
        self._p0 = len(self._v)
        self.real_parameter("d_star", 1.5, "m", "activation distance d* (eq. 23)")
        self.real_parameter("k1", 2.5, "1/s2", "line-of-sight stiffness (eq. 23)")
        self.real_parameter("k2", 0.8, "1/s", "line-of-sight damping (eq. 23)")
        self._d0 = declare_attitude_gains(self)
        self._m0 = declare_model(self)
        self._out0 = len(self._v)
        for name, unit in (("Ub", "N"), ("Mx", "N.m"), ("My", "N.m"), ("Mz", "N.m")):
            self.real_output(name, unit)
        self.real_output("distance", "m", "distance to the nearest enabled neighbour (inf if none)")
        for name in ("a_cmd_x", "a_cmd_y", "a_cmd_z"):
            self.real_output(name, "m/s2", "commanded acceleration (a_d when inactive)")
        # last, so that the Real outputs are one contiguous batch
        self.boolean_output("active", "evasion law in force")
        self._par = None

    def configure(self):
        v = self._v
        d_star, k1, k2 = (float(x) for x in v[self._p0:self._p0 + 3])
        D1 = tuple(float(x) for x in v[self._d0:self._d0 + 9])
        D2 = tuple(float(x) for x in v[self._d0 + 9:self._d0 + 18])
        model = tuple(float(x) for x in v[self._m0:self._m0 + 5])
        slots = [self._nb0 + 9 * k for k in range(K) if v[self._nen[k]]]
        self._par = (bool(v[self._en]), slots, d_star, k1, k2, D1, D2, model)
        return check_supervisor_parameters(d_star, k1, k2, D1, D2, model)

    def update(self, t):
        v = self._v
        enabled, slots, d_star, k1, k2, D1, D2, model = self._par
        o = self._out0
        v[o:o + 9] = _PICK(supervisor_values(v[0:12], v[12:16], v[16:19], v[19:22], v[22:25],
                                             [v[s:s + 9] for s in slots], d_star, k1, k2, D1, D2,
                                             model, enabled))
