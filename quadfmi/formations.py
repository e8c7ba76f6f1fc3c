"""Formations as data: quads, their slots, the leader path and the parameter sets.

A :class:`Formation` is everything needed to write an SSP system
(:func:`quadfmi.ssp.write_formation_sources`): per quad one reference, one
tracking controller, one collision supervisor and one plant component, wired as
in ``design.md``. Quads are listed in index order; the paper's rule (section IV)
that the higher index manoeuvres is kept by letting each supervisor watch only
quads listed before its own.

Run ``python -m quadfmi.formations`` to rewrite the committed sources in
``ssp/`` from the formations defined here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from quadfmi.laws.interfaces import K as SUPERVISOR_SLOTS

#: Neighbour slots of the collision supervisor FMU (``n1_*`` ... ``n4_*``): the interface table's K.
SUPERVISOR_NEIGHBOUR_SLOTS = SUPERVISOR_SLOTS

#: The paper's model parameters, section V (MKS units).
PAPER_MODEL = {"m": 1.0, "Jxx": 0.125 / 4, "Jyy": 0.125 / 4, "Jzz": 0.250 / 4, "g": 9.81}


def _diagonal(name: str, value: float) -> dict[str, float]:
    return {f"{name}_{i}{j}": (value if i == j else 0.0) for i in (1, 2, 3) for j in (1, 2, 3)}


#: The paper's tracking gains, section V: eq. (8) and D1 = D2 = 5 I of eq. (11).
PAPER_TRACKING_GAINS = {
    "a1": 1.0, "a2": 1.0, "b1": 1.0, "b2": 1.0, "c1": 1.0, "c2": 1.0,
    "alpha": 1.0, "beta": 1.0, "gamma": 1.0, "delta": 1.0, "rho": 2.0, "eta": 1.0,
    **_diagonal("D1", 5.0), **_diagonal("D2", 5.0),
}

#: The paper's leader path, section V: x = 10 cos 0.2t, y = 10 sin 0.2t, z = -5.
PAPER_CIRCLE = {
    "path": 0, "center_x": 0.0, "center_y": 0.0, "radius": 10.0, "omega": 0.2, "phase": 0.0,
    "altitude": -5.0,
}

#: The paper's collision avoidance parameters, eq. (23) and section V.
PAPER_SUPERVISOR = {"d_star": 1.5, "k1": 2.5, "k2": 0.8}

#: The barrier filter's parameters (method 1): d_s below every slot distance of the formations
#: here (1.414 m in the arrowhead), so the filter does not hold a formed formation apart.
BARRIER_SUPERVISOR = {"d_s": 1.2, "cbf_k0": 1.0, "cbf_k1": 2.0, "cbf_a_max": 0.0}


@dataclass(frozen=True)
class Quad:
    """One quad of a formation.

    Parameters
    ----------
    name : str
        Quad name; its components are ``<name>_reference``, ``<name>_controller``,
        ``<name>_supervisor`` and ``<name>_plant``.
    offset : (float, float)
        Slot ``o_i* = (xi_i, gamma_i)`` in the path-tangent frame, eq. (15).
    initial_position : (float, float, float)
        Initial ``(x, y, z)`` in NED; all other initial states are zero.
    watches : tuple of str
        Names of earlier quads that this quad's supervisor evades under the paper's rule.
    barrier_watches : tuple of str
        Further quads (any, the leader included) that the barrier filter also watches; the
        neighbour slots are ``watches + barrier_watches``, at most
        :data:`SUPERVISOR_NEIGHBOUR_SLOTS`.
    """

    name: str
    offset: tuple[float, float]
    initial_position: tuple[float, float, float]
    watches: tuple[str, ...] = ()
    barrier_watches: tuple[str, ...] = ()

    @property
    def neighbours(self) -> tuple[str, ...]:
        """The quads wired into the supervisor's neighbour slots, slot 1 first."""
        return self.watches + self.barrier_watches


@dataclass(frozen=True)
class ParameterSet:
    """A named parameter set: whether the supervisors act, their method and constants.

    ``method`` 0 (the paper's rule) uses the slots of ``Quad.watches``; 1 (the barrier filter)
    every wired slot, with the constants ``barrier``.
    """

    name: str
    supervisor_enabled: bool
    supervisor: dict[str, float] = field(default_factory=lambda: dict(PAPER_SUPERVISOR))
    method: int = 0
    barrier: dict[str, float] = field(default_factory=lambda: dict(BARRIER_SUPERVISOR))


@dataclass(frozen=True)
class Formation:
    """A formation of quads following one leader path (eqs. 14-15)."""

    name: str
    description: str
    quads: tuple[Quad, ...]
    parameter_sets: tuple[ParameterSet, ...]
    path: dict[str, float] = field(default_factory=lambda: dict(PAPER_CIRCLE))
    model: dict[str, float] = field(default_factory=lambda: dict(PAPER_MODEL))
    tracking_gains: dict[str, float] = field(default_factory=lambda: dict(PAPER_TRACKING_GAINS))
    stop_time: float = 20.0
    step: float = 1e-3

    def __post_init__(self):
        seen: list[str] = []
        for quad in self.quads:
            if quad.name in seen:
                raise ValueError(f"formation {self.name}: quad name {quad.name!r} used twice")
            if len(quad.neighbours) > SUPERVISOR_NEIGHBOUR_SLOTS:
                raise ValueError(
                    f"formation {self.name}: quad {quad.name} watches {len(quad.neighbours)} neighbours, "
                    f"the supervisor has {SUPERVISOR_NEIGHBOUR_SLOTS} slots")
            names = [q.name for q in self.quads]
            for other in quad.barrier_watches:
                if other not in names or other == quad.name or other in quad.watches:
                    raise ValueError(f"formation {self.name}: quad {quad.name} barrier-watches {other!r}, "
                                     "which is not another quad of the formation or is watched already")
            for other in quad.watches:
                if other not in seen:
                    raise ValueError(
                        f"formation {self.name}: quad {quad.name} watches {other!r}, "
                        "which is not an earlier quad of the formation")
            seen.append(quad.name)


PAPER_EXAMPLES = (
    ParameterSet("example1", supervisor_enabled=False),
    ParameterSet("example2", supervisor_enabled=True),
)

#: The paper's examples and the barrier filter on every wired slot (the same gains and start).
WITH_BARRIER = PAPER_EXAMPLES + (ParameterSet("cbf", supervisor_enabled=True, method=1),)

#: The paper's three-quad arrowhead, Fig. 1 and section V (Examples 1 and 2). As in the paper,
#: follower 2 evades follower 1 and, under the paper's rule, nobody watches the leader (the
#: barrier filter, set ``cbf``, watches every pair, reciprocally): the leader-follower slot distance
#: is sqrt(2) = 1.414 m < d* = 1.5 m, so a supervisor watching the leader would stay engaged in
#: the formation itself and never let it close (measured: follower 2's error stays ~2 m).
ARROWHEAD = Formation(
    name="arrowhead",
    description="Arogeti & Ailon, section V: three quads in an arrowhead on a 10 m circle",
    quads=(
        Quad("leader", (0.0, 0.0), (0.0, 0.0, -5.0), barrier_watches=("follower1", "follower2")),
        Quad("follower1", (-1.0, 1.0), (12.0, 2.0, -5.0), barrier_watches=("leader", "follower2")),
        Quad("follower2", (-1.0, -1.0), (8.0, -1.0, -5.0), watches=("follower1",),
             barrier_watches=("leader",)),
    ),
    parameter_sets=WITH_BARRIER,
)

#: Six quads in a horizontal plane as in the paper's Fig. 3 (the paper gives no numbers for it).
#: Slots are 2 m apart in three ranks, so every slot distance (>= 2.83 m) exceeds d* = 1.5 m and
#: the supervisors can rest once the formation has formed; initial positions are scattered
#: around the circle's start so that paths cross.
SIX_QUAD = Formation(
    name="sixquad",
    description="Arogeti & Ailon, Fig. 3: six quads in three ranks on a 10 m circle",
    quads=(
        Quad("leader", (0.0, 0.0), (0.0, 0.0, -5.0)),
        Quad("follower1", (-2.0, 2.0), (12.0, 2.0, -5.0), watches=("leader",)),
        Quad("follower2", (-2.0, -2.0), (8.0, -1.0, -5.0), watches=("follower1", "leader")),
        Quad("follower3", (-4.0, 4.0), (6.0, 3.0, -5.0), watches=("follower1",)),
        Quad("follower4", (-4.0, 0.0), (13.0, -3.0, -5.0), watches=("follower1", "follower2")),
        Quad("follower5", (-4.0, -4.0), (9.0, -4.0, -5.0), watches=("follower2", "follower4")),
    ),
    parameter_sets=PAPER_EXAMPLES,
)

FORMATIONS = (ARROWHEAD, SIX_QUAD)


#: Slot layouts of :func:`generate_formation`.
LAYOUTS = ("grid", "vee")


def slot_offsets(n_quads: int, layout: str = "grid", spacing: float = 2.0) -> list[tuple[float, float]]:
    """Slot offsets ``(xi_i, gamma_i)`` of eq. (15) for ``n_quads`` quads, the leader's first.

    ``grid``: ranks of ``ceil(sqrt(n))`` slots, ``spacing`` apart, behind the leader, which flies
    in the middle of the front rank. ``vee``: the leader at the tip, followers alternately on the
    right and left arm, rank ``r`` at ``(-r spacing, -+r spacing)`` (with ``spacing = 1`` and three
    quads, the paper's arrowhead). After the leader, slots are listed nearest to it first.
    """
    if n_quads < 1:
        raise ValueError(f"a formation needs at least one quad, got {n_quads}")
    if not (math.isfinite(spacing) and spacing > 0.0):
        raise ValueError(f"the slot spacing must be a positive number, got {spacing}")
    if layout == "vee":
        return [(0.0, 0.0)] + [(-spacing * ((k + 1) // 2), spacing * ((k + 1) // 2) * (1 if k % 2 else -1))
                               for k in range(1, n_quads)]
    if layout != "grid":
        raise ValueError(f"unknown layout {layout!r} (one of {', '.join(LAYOUTS)})")
    columns = math.ceil(math.sqrt(n_quads))
    lead = (columns - 1) // 2
    cells = [(0.0 - spacing * r, spacing * (c - lead)) for r in range(math.ceil(n_quads / columns))
             for c in range(columns)]
    cells.sort(key=lambda o: (math.hypot(*o), -o[0], o[1]))   # the leader's (0, 0) first
    return cells[:n_quads]


def generate_formation(n_quads: int, layout: str = "grid", spacing: float = 2.0, watch: int = 2,
                       start: str = "mirrored", name: str | None = None,
                       path: dict | None = None) -> Formation:
    """A formation of any size following the paper's leader path (or ``path``).

    Parameters
    ----------
    n_quads : int
        Number of quads, the leader included.
    layout, spacing
        Slot layout and distance (m), see :func:`slot_offsets`.
    watch : int
        Each follower's supervisor watches the ``watch`` nearest slots among the quads listed
        before it (the paper's rule: the higher index manoeuvres), at most
        :data:`SUPERVISOR_NEIGHBOUR_SLOTS`.
    start : {"mirrored", "slots"}
        Initial positions: ``slots`` puts every quad on its slot at ``t = 0`` (the formation has
        formed); ``mirrored`` reflects every follower's slot through the leader's (ahead of it
        instead of behind), so that the followers cross the formation to reach their slots.
    name : str, optional
        Formation name (default ``<layout><n_quads>``).
    path : dict, optional
        Leader-path parameters of the reference FMU (default: the paper's circle).

    Returns
    -------
    Formation
        With the parameter sets ``example1`` (supervisors off) and ``example2`` (on, the paper's
        d*, k1, k2).
    """
    if not 0 <= watch <= SUPERVISOR_NEIGHBOUR_SLOTS:
        raise ValueError(f"watch = {watch}: the supervisor has {SUPERVISOR_NEIGHBOUR_SLOTS} neighbour slots")
    if start not in ("mirrored", "slots"):
        raise ValueError(f"unknown start {start!r} (mirrored or slots)")
    path = dict(PAPER_CIRCLE if path is None else path)
    offsets = slot_offsets(n_quads, layout, spacing)
    leader_start, heading = _path_start(path)
    c, s = math.cos(heading), math.sin(heading)
    sign = -1.0 if start == "mirrored" else 1.0
    quads = []
    for i, (xi, gamma) in enumerate(offsets):
        dx, dy = sign * xi, sign * gamma
        position = (leader_start[0] + c * dx - s * dy, leader_start[1] + s * dx + c * dy, path["altitude"])
        earlier = sorted(range(i), key=lambda j: (math.dist(offsets[i], offsets[j]), j))[:watch]
        quads.append(Quad("leader" if i == 0 else f"follower{i}", (xi, gamma), position,
                          watches=tuple("leader" if j == 0 else f"follower{j}" for j in earlier)))
    return Formation(name=name or f"{layout}{n_quads}",
                     description=f"{n_quads} quads in a {layout} {spacing:g} m apart, {start} start, "
                                 f"each supervisor watching its {watch} nearest earlier slots",
                     quads=tuple(quads), parameter_sets=PAPER_EXAMPLES, path=path)


def _path_start(path: dict) -> tuple[tuple[float, float], float]:
    """The leader reference's position and heading at ``t = 0`` (eq. 14), by the reference law."""
    from quadfmi.laws.reference import PathParameters, slot_reference

    names = PathParameters.__slots__
    reference = slot_reference(PathParameters(**{k: path[k] for k in names if k in path}), 0.0)
    return (reference[0], reference[1]), reference[15]


def main() -> None:
    from quadfmi.build import PROJECT_DIR
    from quadfmi.ssp import write_formation_sources

    for formation in FORMATIONS:
        folder = write_formation_sources(formation, Path(PROJECT_DIR, "ssp", formation.name))
        print(f"{formation.name}: {folder}")


if __name__ == "__main__":
    main()
