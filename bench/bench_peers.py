"""Benchmark: the project's master against the simulators a researcher would pick instead.

For N quads (``--sizes``, default 1, 48 and 1000), each hovering or flying its formation for
``--stop-time`` seconds at the step ``--step``, one after the other in one process, one thread
each (``torch.set_num_threads(1)``, one BLAS thread), so that the ratios hold on a shared machine:

* ``quadfmi``: a generated grid formation's ``example2`` in the master
  (:func:`quadfmi.master.simulate`, the plant positions recorded), charged with its step loop's
  wall time (``stats["wall_time"]``, set-up apart). Per quad and step: the reference, the flatness
  tracking controller, the collision supervisor (the paper's rule over its watched neighbours)
  and the plant (rigid body, Euler angles, thrust and torques as inputs, RK4), four FMUs coupled
  through FMI calls, and the run summary's pairs within reach.
* ``rotorpy simulate``: RotorPy 3.0's sequential ``simulate`` (Hummingbird, ``SE3Control``,
  hover trajectory, no wind, its IMU and motion-capture models, null estimator), one call per quad
  (its vehicles do not interact): above ``--sequential-quads`` quads it runs that many and the
  time is scaled to N (said in the table). Per step: the SE(3) controller, motor speeds with
  first-order rotor dynamics, rotor thrust and drag torques, aerodynamic drag, quaternion
  attitude, an adaptive RK45 step (``scipy.integrate.solve_ivp``), the IMU and motion-capture
  models.
* ``rotorpy batched``: its ``BatchedMultirotor`` and ``BatchedSE3Control`` under
  ``simulate_batch`` on torch's CPU, ``rk4`` (the same model as the sequential one, every
  vehicle in one tensor).
* ``pybullet``: gym-pybullet-drones' dynamics (its ``Physics.PYB``) set up from pybullet alone:
  a Crazyflie 2.x body (27 g, its inertia) per quad, four rotor forces ``kf w^2`` and the yaw
  torque ``km w^2`` applied in the body frame each step, ``stepSimulation`` at ``--step``
  (gym-pybullet-drones' default is 1/240 s) with collision detection between every body; the
  rotor speeds held at hover (gym-pybullet-drones' controllers are its own Python, left out).

What each simulates per step that another does not: quadfmi has no rotors, motors, aerodynamics,
sensors or contacts, but a controller, a supervisor and a plant as separate FMUs exchanging
values through FMI calls, and the pairwise distances; RotorPy has rotor dynamics, drag, wind,
sensors and an adaptive integrator, no interaction between vehicles; pybullet has contacts
between the bodies and no controller.

    python bench/bench_peers.py [--sizes 1 48 1000] [--stop-time 1] [--step 0.001]
                                [--sequential-quads 4] [--write-docs]

Prints per size and simulator the wall time, the quad-steps per second, the microseconds per
quad-step and the real-time factor of the whole formation (simulated s per wall s); with
``--write-docs`` the table goes into docs/benchmarks.md (``bench_peers`` markers).
Needs the ``peers`` extra (``pip install -e '.[peers]'``: rotorpy, torch, pybullet).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

try:
    import pybullet
    import rotorpy  # noqa: F401
    import torch
except ImportError as exc:
    raise SystemExit(f"bench_peers: needs the peers extra (pip install -e '.[peers]'): {exc}") from None

from quadfmi.build import build  # noqa: E402
from quadfmi.master import simulate  # noqa: E402
from quadfmi.ssp.formations import generate_formation  # noqa: E402
from quadfmi.ssp.writer import pack_ssp, write_formation_sources  # noqa: E402

#: Crazyflie 2.x as gym-pybullet-drones' cf2x.urdf gives it: mass (kg), inertia (kg m^2), arm
#: (m), thrust and drag-torque coefficients (N / (rad/s)^2, N m / (rad/s)^2), half extents (m).
CF2X = {"mass": 0.027, "inertia": (1.4e-5, 1.4e-5, 2.17e-5), "arm": 0.0397, "kf": 3.16e-10, "km": 7.94e-12,
        "half_extents": (0.06, 0.06, 0.015)}


def quadfmi_loop(n: int, stop_time: float, step: float, tmp: Path) -> float:
    """The master's step loop wall time over a generated grid of ``n`` quads."""
    formation = generate_formation(n, layout="grid")
    source = write_formation_sources(formation, tmp / formation.name)
    ssp = pack_ssp(source, build()["QuadPlant.fmu"].parent, tmp / f"{formation.name}.ssp")
    stats: dict = {}
    outputs = [f"{q.name}_plant.{a}" for q in formation.quads for a in "xyz"]
    simulate(ssp, parameter_set="example2", stop_time=stop_time, step=step, outputs=outputs, stats=stats)
    return stats["wall_time"]


def rotorpy_sequential(n: int, stop_time: float, step: float) -> float:
    """Wall time of ``n`` calls of RotorPy's ``simulate``, each one hovering vehicle."""
    from rotorpy.controllers.quadrotor_control import SE3Control
    from rotorpy.estimators.nullestimator import NullEstimator
    from rotorpy.sensors.external_mocap import MotionCapture
    from rotorpy.sensors.imu import Imu
    from rotorpy.simulate import simulate as rotorpy_simulate
    from rotorpy.trajectories.hover_traj import HoverTraj
    from rotorpy.vehicles.hummingbird_params import quad_params
    from rotorpy.vehicles.multirotor import Multirotor
    from rotorpy.wind.default_winds import NoWind
    from rotorpy.world import World

    world = World.empty([-1000, 1000, -1000, 1000, -1000, 1000])
    seconds = 0.0
    for q in range(n):
        start = np.array([2.0 * q, 0.0, 0.0])
        state = {"x": start, "v": np.zeros(3), "q": np.array([0, 0, 0, 1.0]), "w": np.zeros(3),
                 "wind": np.zeros(3), "rotor_speeds": np.full(4, 1788.53)}
        vehicle = Multirotor(quad_params, initial_state=state)
        mocap = MotionCapture(sampling_rate=1 / step, mocap_params={
            "pos_noise_density": np.zeros(3), "vel_noise_density": np.zeros(3), "att_noise_density": np.zeros(3),
            "rate_noise_density": np.zeros(3), "vel_artifact_max": 0, "vel_artifact_prob": 0,
            "rate_artifact_max": 0, "rate_artifact_prob": 0})
        t0 = time.perf_counter()
        rotorpy_simulate(world, state, vehicle, SE3Control(quad_params), HoverTraj(x0=start), NoWind(), Imu(),
                         mocap, NullEstimator(), stop_time, step, 0.25, use_mocap=False, terminate=False)
        seconds += time.perf_counter() - t0
    return seconds


def rotorpy_batched(n: int, stop_time: float, step: float) -> float:
    """Wall time of RotorPy's ``simulate_batch`` of ``n`` hovering vehicles (torch CPU, rk4)."""
    from rotorpy.controllers.quadrotor_control import BatchedSE3Control
    from rotorpy.sensors.imu import BatchedImu
    from rotorpy.simulate import simulate_batch
    from rotorpy.trajectories.hover_traj import BatchedHoverTraj
    from rotorpy.vehicles.hummingbird_params import quad_params
    from rotorpy.vehicles.multirotor import BatchedMultirotor, BatchedMultirotorParams
    from rotorpy.world import World

    device = torch.device("cpu")
    x0 = np.column_stack([2.0 * np.arange(n), np.zeros(n), np.zeros(n)])
    states = {"x": torch.tensor(x0, dtype=torch.double), "v": torch.zeros(n, 3, dtype=torch.double),
              "q": torch.tensor([[0, 0, 0, 1.0]] * n, dtype=torch.double), "w": torch.zeros(n, 3, dtype=torch.double),
              "wind": torch.zeros(n, 3, dtype=torch.double),
              "rotor_speeds": torch.full((n, 4), 1788.53, dtype=torch.double)}
    params = BatchedMultirotorParams([quad_params] * n, n, device)
    vehicles = BatchedMultirotor(params, n, states, device, integrator="rk4")
    t0 = time.perf_counter()
    simulate_batch(World.empty([-1000, 1000 + 2.0 * n, -1000, 1000, -1000, 1000]), states, vehicles,
                   BatchedSE3Control(params, n, device), BatchedHoverTraj(n, x0=x0, device=device), None,
                   BatchedImu(n, device=device), np.full(n, stop_time), step, 0.25, terminate=False,
                   check_collisions=False)
    return time.perf_counter() - t0


def pybullet_bodies(n: int, stop_time: float, step: float) -> float:
    """Wall time of ``n`` Crazyflie bodies under gym-pybullet-drones' PYB physics at hover."""
    client = pybullet.connect(pybullet.DIRECT)
    try:
        pybullet.setGravity(0, 0, -9.8, physicsClientId=client)
        pybullet.setTimeStep(step, physicsClientId=client)
        shape = pybullet.createCollisionShape(pybullet.GEOM_BOX, halfExtents=CF2X["half_extents"],
                                              physicsClientId=client)
        bodies = []
        for q in range(n):
            body = pybullet.createMultiBody(CF2X["mass"], shape, basePosition=[2.0 * (q % 32), 2.0 * (q // 32), 1.0],
                                            physicsClientId=client)
            pybullet.changeDynamics(body, -1, localInertiaDiagonal=CF2X["inertia"], physicsClientId=client)
            bodies.append(body)
        hover = np.sqrt(CF2X["mass"] * 9.8 / (4 * CF2X["kf"]))
        force = CF2X["kf"] * hover ** 2
        yaw = float(np.dot([-1.0, 1.0, -1.0, 1.0], np.full(4, CF2X["km"] * hover ** 2)))   # its z torque
        arm = CF2X["arm"] / np.sqrt(2.0)
        rotors = [(arm, -arm, 0.0), (-arm, -arm, 0.0), (-arm, arm, 0.0), (arm, arm, 0.0)]
        t0 = time.perf_counter()
        for _ in range(round(stop_time / step)):
            for body in bodies:             # gym-pybullet-drones' _physics(): per rotor, then the yaw torque
                for position in rotors:
                    pybullet.applyExternalForce(body, -1, (0, 0, force), position, pybullet.LINK_FRAME,
                                                physicsClientId=client)
                pybullet.applyExternalTorque(body, -1, (0, 0, yaw), pybullet.LINK_FRAME,
                                             physicsClientId=client)
            pybullet.stepSimulation(physicsClientId=client)
        return time.perf_counter() - t0
    finally:
        pybullet.disconnect(client)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 48, 1000])
    parser.add_argument("--stop-time", type=float, default=1.0)
    parser.add_argument("--step", type=float, default=1e-3)
    parser.add_argument("--sequential-quads", type=int, default=4,
                        help="RotorPy's simulate runs at most this many quads, its time scaled to N")
    parser.add_argument("--write-docs", action="store_true",
                        help="write the table into docs/benchmarks.md (between its bench_peers markers)")
    args = parser.parse_args(argv)
    from page import PageTable

    torch.set_num_threads(1)
    table = PageTable("bench_peers", ["quads", "simulator", "wall (s)", "us / quad-step", "RTF", "x quadfmi"],
                      enabled=args.write_docs, align="rlrrrr")
    T, h = args.stop_time, args.step
    print(f"{T:g} s at h = {h:g} s ({round(T / h)} steps), one thread, load {os.getloadavg()[0]:.1f}")
    print(f"{'quads':>5} {'simulator':<22} {'wall [s]':>9} {'us/quad-step':>13} {'RTF':>8} {'x quadfmi':>9}")
    with tempfile.TemporaryDirectory(prefix="quadfmi-bench-peers-") as tmp:
        quadfmi_loop(2, 10 * h, h, Path(tmp))      # first calls in the process (loading), untimed
        rotorpy_sequential(1, 10 * h, h)
        rotorpy_batched(2, 10 * h, h)
        for n in args.sizes:
            ran = min(n, args.sequential_quads)
            runs = {"quadfmi (4 FMUs a quad)": (quadfmi_loop(n, T, h, Path(tmp)), ""),
                    "rotorpy simulate": (rotorpy_sequential(ran, T, h) * n / ran,
                                         f" (run on {ran}, scaled)" if ran < n else ""),
                    "rotorpy batched (torch)": (rotorpy_batched(n, T, h), ""),
                    "pybullet (PYB physics)": (pybullet_bodies(n, T, h), "")}
            base = runs["quadfmi (4 FMUs a quad)"][0]
            for name, (seconds, note) in runs.items():
                per = 1e6 * seconds / (n * round(T / h))
                print(f"{n:5d} {name:<22} {seconds:9.3f} {per:13.2f} {T / seconds:8.3g} {seconds / base:9.2f}{note}",
                      flush=True)
                table.add(n, name + note, f"{seconds:.3g}", f"{per:.3g}", f"{T / seconds:.3g}", f"{seconds / base:.2g}")
    print(f"load {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main()
