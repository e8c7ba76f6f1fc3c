"""Benchmark: the per-step cost of each controller FMU through fmpy, against a trivial pythonfmu FMU
and against an empty call on the same FMU.

The trivial FMU (one Real input copied to one Real output, a plain pythonfmu ``Fmi2Slave``) is
built in this run into a temporary folder and timed in the same process, interleaved with the
controller FMUs, so the ratios hold on a shared, noisy machine even when absolute times drift.

    python bench/bench_controllers.py [--steps 20000] [--repeat 5] [--out build] [--controllers native|python]

``--controllers`` picks the variant (``quadfmi build --controllers``; default native). For each
FMU it reports the median over ``--repeat`` runs of

* ``empty``: an ``fmi2GetReal`` of no variables through fmpy's ctypes function (the call
  overhead of this FMU: what a doStep costs beyond it is the FMU's own work);
* ``doStep``: one ``fmi2DoStep`` call (h = 1 ms);
* ``step``: what a master pays per communication step: one batched ``setReal`` of all
  inputs, ``doStep``, one batched ``getReal`` of all outputs, through fmpy's ``FMU2Slave``
  methods (which convert the Python lists to ctypes arrays on every call);
* ``raw step``: the same three calls on fmpy's ctypes functions with preallocated arrays (what
  a master that batches value references can do);

in microseconds and as ratios to the trivial FMU's (``doStep`` also to ``empty``).  The inputs are those of a quad converging
to the paper's follower-1 slot (the supervisor is timed once inactive and once active, with a
neighbour inside ``d*``).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout without install

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from quadfmi.fmu.controllers import DEFAULT_VARIANT, VARIANTS, build_controller_fmus
from quadfmi.laws import PathParameters, slot_reference, tracking_law
from quadfmi.paths import build_dir

TRIVIAL_SOURCE = '''
from pythonfmu import Fmi2Slave, Fmi2Causality, Real


class Trivial(Fmi2Slave):
    """One input copied to one output."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.y = 0.0
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        self.y = self.u
        return True
'''

STATE = ["x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi", "p", "q", "r"]
REF = ["x_ref", "y_ref", "z_ref", "vx_ref", "vy_ref", "vz_ref", "ax_ref", "ay_ref", "az_ref",
       "jx_ref", "jy_ref", "jz_ref", "sx_ref", "sy_ref", "sz_ref"]


def build_trivial(out_dir: Path) -> Path:
    from pythonfmu import FmuBuilder
    script = out_dir / "trivial_src" / "trivial.py"
    script.parent.mkdir(parents=True, exist_ok=True)
    script.write_text(TRIVIAL_SOURCE)
    return Path(FmuBuilder.build_FMU(script, dest=out_dir / "Trivial.fmu"))


class Instance:
    def __init__(self, path: Path, name: str, params=None, bools=None, inputs=None):
        md = read_model_description(path)
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(path),
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        if params:
            self.fmu.setReal([self.vr[k] for k in params], list(params.values()))
        if bools:
            self.fmu.setBoolean([self.vr[k] for k in bools], list(bools.values()))
        self.inputs = [v.valueReference for v in md.modelVariables
                       if v.causality == "input" and v.type == "Real"]
        self.outputs = [v.valueReference for v in md.modelVariables
                        if v.causality == "output" and v.type == "Real"]
        names = {v.valueReference: v.name for v in md.modelVariables if v.type == "Real"}
        self.values = [float((inputs or {}).get(names[vr], 0.0)) for vr in self.inputs]
        self.fmu.setReal(self.inputs, self.values)
        self.fmu.exitInitializationMode()
        self.k = 0          # communication steps taken: each doStep starts at the FMU's own time

    def time(self, steps: int, h: float = 1e-3):
        fmu, ins, outs, vals = self.fmu, self.inputs, self.outputs, self.values
        k0 = self.k
        t0 = time.perf_counter()
        for k in range(k0, k0 + steps):
            fmu.doStep(k * h, h)
        t_do = (time.perf_counter() - t0) / steps
        t0 = time.perf_counter()
        for k in range(k0 + steps, k0 + 2 * steps):
            fmu.setReal(ins, vals)
            fmu.doStep(k * h, h)
            fmu.getReal(outs)
        t_step = (time.perf_counter() - t0) / steps
        from fmpy.fmi2 import fmi2Real, fmi2ValueReference
        cin = (fmi2ValueReference * len(ins))(*ins)
        cval = (fmi2Real * len(ins))(*vals)
        cout = (fmi2ValueReference * len(outs))(*outs)
        oval = (fmi2Real * len(outs))()
        set_, do_, get_, comp = fmu.fmi2SetReal, fmu.fmi2DoStep, fmu.fmi2GetReal, fmu.component
        nin, nout = len(ins), len(outs)
        t0 = time.perf_counter()
        for k in range(k0 + 2 * steps, k0 + 3 * steps):
            set_(comp, cin, nin, cval)
            do_(comp, k * h, h, 1)
            get_(comp, cout, nout, oval)
        t_raw = (time.perf_counter() - t0) / steps
        self.k = k0 + 3 * steps
        t0 = time.perf_counter()
        for _ in range(steps):
            get_(comp, cout, 0, oval)
        t_empty = (time.perf_counter() - t0) / steps
        return t_empty, t_do, t_step, t_raw

    def free(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--out", default=str(build_dir()))
    ap.add_argument("--controllers", choices=VARIANTS, default=DEFAULT_VARIANT)
    args = ap.parse_args(argv)

    out = Path(args.out) if args.controllers == DEFAULT_VARIANT else Path(args.out) / args.controllers
    fmus = {p.name: p for p in build_controller_fmus(out / "fmus", variant=args.controllers)}
    ref = slot_reference(PathParameters(), 0.0, -1.0, 1.0)
    state = dict(zip(STATE, (12.0, 2.0, -5.0, 0.1, -0.2, 0.0, 0.02, -0.03, 0.0, 0.1, 0.05, 0.0)))
    refs = dict(zip(REF, ref[:15]))
    track = tracking_law(list(state.values()), ref[:15])
    cmd = dict(Ub_cmd=track.Ub, Mx_cmd=track.Mx, My_cmd=track.My, Mz_cmd=track.Mz,
               ad_x=track.ad_x, ad_y=track.ad_y, ad_z=track.ad_z,
               ad_dot_x=track.ad_dot_x, ad_dot_y=track.ad_dot_y, ad_dot_z=track.ad_dot_z,
               ad_ddot_x=track.ad_ddot_x, ad_ddot_y=track.ad_ddot_y, ad_ddot_z=track.ad_ddot_z)
    far = dict(n1_x=30.0, n1_y=2.0, n1_z=-5.0, n2_x=-30.0, n2_y=2.0, n2_z=-5.0)
    near = dict(n1_x=12.8, n1_y=2.5, n1_z=-5.0, n1_vx=-0.5, n2_x=-30.0, n2_y=2.0, n2_z=-5.0)
    with tempfile.TemporaryDirectory(prefix="quadfmi_bench_") as tmp:
        trivial = build_trivial(Path(tmp))
        cases = {
            "Trivial (1 in -> 1 out)": lambda: Instance(trivial, "trivial"),
            "FormationReference": lambda: Instance(fmus["FormationReference.fmu"], "ref",
                                                   params=dict(offset_x=-1.0, offset_y=1.0)),
            "FormationReference, figure-eight": lambda: Instance(
                fmus["FormationReference.fmu"], "ref8", params=dict(offset_x=-1.0, offset_y=1.0)),
            "TrackingController": lambda: Instance(fmus["TrackingController.fmu"], "ctl",
                                                   inputs={**state, **refs}),
            "CollisionSupervisor, inactive": lambda: Instance(
                fmus["CollisionSupervisor.fmu"], "sup", inputs={**state, **cmd, **far}),
            "CollisionSupervisor, active": lambda: Instance(
                fmus["CollisionSupervisor.fmu"], "sup2", inputs={**state, **cmd, **near}),
        }
        instances = {name: make() for name, make in cases.items()}
        # the figure-eight path is an Integer parameter: set it through a fresh instance
        fig = instances["FormationReference, figure-eight"]
        fig.free()
        md = read_model_description(fmus["FormationReference.fmu"])
        vr = {v.name: v.valueReference for v in md.modelVariables}
        fig.fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmus["FormationReference.fmu"]),
                            modelIdentifier="FormationReference", instanceName="ref8b")
        fig.fmu.instantiate()
        fig.fmu.setupExperiment(startTime=0.0)
        fig.fmu.enterInitializationMode()
        fig.fmu.setInteger([vr["path"]], [2])
        fig.fmu.setReal([vr["offset_x"], vr["offset_y"]], [-1.0, 1.0])
        fig.fmu.exitInitializationMode()
        fig.k = 0

        sup = instances["CollisionSupervisor, active"]
        active_vr = read_model_description(fmus["CollisionSupervisor.fmu"])
        active_vr = {v.name: v.valueReference for v in active_vr.modelVariables}["active"]
        sup.fmu.doStep(0.0, 1e-3)
        sup.k = 1
        if not sup.fmu.getBoolean([active_vr])[0]:
            print("warning: the 'active' supervisor case is not active", file=sys.stderr)

        samples = {name: ([], [], [], []) for name in cases}
        for _ in range(args.repeat):
            for name, inst in instances.items():     # interleaved: drift hits all alike
                for series, value in zip(samples[name], inst.time(args.steps)):
                    series.append(value)
        for inst in instances.values():
            inst.free()

    med = {name: tuple(statistics.median(x) for x in series) for name, series in samples.items()}
    base = med["Trivial (1 in -> 1 out)"]
    print(f"{args.controllers} controllers, python {sys.version.split()[0]}, {args.steps} steps x "
          f"{args.repeat} repeats, h = 1 ms, medians; ratios to the trivial pythonfmu FMU")
    print(f"{'FMU':34s} {'in/out':>6s} {'empty us':>8s} {'doStep us':>9s} {'/empty':>6s} {'ratio':>5s} "
          f"{'step us':>8s} {'ratio':>5s} {'raw step us':>11s} {'ratio':>5s}")
    for name, (empty, t_do, t_step, t_raw) in med.items():
        inst = instances[name]
        io = f"{len(inst.inputs)}/{len(inst.outputs)}"
        _, b_do, b_step, b_raw = base
        print(f"{name:34s} {io:>6s} {empty * 1e6:8.2f} {t_do * 1e6:9.2f} {t_do / empty:6.2f} "
              f"{t_do / b_do:5.2f} {t_step * 1e6:8.2f} {t_step / b_step:5.2f} {t_raw * 1e6:11.2f} "
              f"{t_raw / b_raw:5.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
