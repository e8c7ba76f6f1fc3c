"""Formations as data: quads, their slots, the leader path and the parameter sets.

A :class:`Formation` is everything needed to write an SSP system
(:func:`quadfmi.ssp.writer.write_formation_sources`): per quad one reference, one
tracking controller, one collision supervisor and one plant component, wired as
:func:`quadfmi.ssp.writer.formation_connections` does (``docs/architecture.md``, "The SSP systems"). Quads are listed in index order; the paper's rule (section IV)
that the higher index manoeuvres is kept by letting each supervisor watch only
quads listed before its own.

Run ``python -m quadfmi.ssp`` to rewrite the committed sources in ``ssp/`` from
the formations defined here (this module imports nothing of the SSP writer).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from quadfmi.laws.barrier import BarrierParameters
from quadfmi.laws.interfaces import K as SUPERVISOR_SLOTS

#: Neighbour slots of the collision supervisor FMU (``n1_*`` ...): the interface table's K.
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
BARRIER_SUPERVISOR = dict(zip(("d_s", "cbf_k0", "cbf_k1", "cbf_a_max", "cbf_turn", "cbf_margin"), BarrierParameters()))

#: The supervisors' attitude gains under the barrier filter (eq. 11's D1, D2 in the realisation
#: of its command): attitude error poles at -10 (double), ten times the barrier condition's own
#: (k0 = 1, k1 = 2: a double pole at -1).  The filter certifies the commanded acceleration and the
#: plant realises it through the attitude loop; a kink of the command (an active set changing)
#: kicks the attitude rate by some Δ, and the velocity error the kick leaves is g Δ / D1 (the
#: impulse response of (13) integrates to 1 / D1).  With the paper's D1 = D2 = 5 I (poles -1.38,
#: -3.62, not separated from the barrier's) that was 20 times larger: up to 2 m/s² of the command
#: unrealised for about a second, and 18 of 1000 random arrowhead starts closer than d_s (worst
#: 0.885 m; docs/supervision.md).  The barrier sets' tracking controllers fly with them too.
BARRIER_ATTITUDE_GAINS = {**_diagonal("D1", 100.0), **_diagonal("D2", 20.0)}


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
    goal_offset : (float, float), optional
        A show's slot at the end of its transition (``path``'s ``transition_*``, docs/shows.md).
    """

    name: str
    offset: tuple[float, float]
    initial_position: tuple[float, float, float]
    watches: tuple[str, ...] = ()
    barrier_watches: tuple[str, ...] = ()
    goal_offset: tuple[float, float] | None = None

    @property
    def neighbours(self) -> tuple[str, ...]:
        """The quads wired into the supervisor's neighbour slots, slot 1 first."""
        return self.watches + self.barrier_watches


@dataclass(frozen=True)
class RadioLink:
    """The link of every radio component in a parameter set (``Radio.fmu``, docs/radio.md).

    ``latency`` and ``period`` in seconds, whole multiples of the formation's step (the radio
    counts them in steps); a two-state Gilbert-Elliott channel: ``p_good_bad``, ``p_bad_good``
    per packet, the loss probabilities ``loss_good`` and ``loss_bad`` of its states; the noise's
    standard deviations on position (m) and velocity (m/s); ``range`` (m); ``seed``.
    """

    name: str
    latency: float
    period: float = 1e-3
    p_good_bad: float = 0.0
    p_bad_good: float = 1.0
    loss_good: float = 0.0
    loss_bad: float = 1.0
    noise_position: float = 0.0
    noise_velocity: float = 0.0
    range: float = 1.0e6
    seed: int = 0

    def loss_rate(self) -> float:
        """The long-run share of packets lost: the chain's stationary mix of its two states."""
        moving = self.p_good_bad + self.p_bad_good
        bad = self.p_good_bad / moving if moving > 0.0 else 0.0
        return (1.0 - bad) * self.loss_good + bad * self.loss_bad


def _bursty(name: str, latency: float, loss: float, burst: float) -> RadioLink:
    """A link losing every packet in its bad state: ``loss`` of them in bursts of ``burst``
    packets on average (p_bad_good = 1 / burst, p_good_bad from the stationary share)."""
    p_bad_good = 1.0 / burst
    return RadioLink(name, latency, p_good_bad=loss * p_bad_good / (1.0 - loss), p_bad_good=p_bad_good,
                     loss_good=0.0, loss_bad=1.0)


#: Typical links at the formations' 1 ms step, every packet broadcast each step: late but
#: lossless (one step, 20 ms), 50 ms losing 10 % independently, 100 ms losing 30 % in bursts of
#: 10 packets on average.
RADIO_LINKS = (
    RadioLink("ideal", 1e-3),
    RadioLink("20ms", 0.020),
    RadioLink("50ms-loss10", 0.050, loss_good=0.1),
    _bursty("100ms-burst30", 0.100, loss=0.3, burst=10.0),
)


@dataclass(frozen=True)
class ParameterSet:
    """A named parameter set: whether the supervisors act, their method and constants.

    ``method`` 0 (the paper's rule) uses the slots of ``Quad.watches``; 1 (the barrier filter)
    and 2 (the age-aware one) every wired slot, with the supervisors' values ``barrier`` (the filter's constants and the
    attitude gains of its realisation, :data:`BARRIER_ATTITUDE_GAINS`), except the leader's
    (the first quad's) unless ``leader_share`` is set: then the leader yields, taking that share
    of the deficit of each pair with a quad it watches, the quad the rest (:func:`barrier_share`).
    """

    name: str
    supervisor_enabled: bool
    supervisor: dict[str, float] = field(default_factory=lambda: dict(PAPER_SUPERVISOR))
    method: int = 0
    barrier: dict[str, float] = field(default_factory=lambda: {**BARRIER_SUPERVISOR, **BARRIER_ATTITUDE_GAINS})
    leader_share: float | None = None
    #: the radio components' link (None: the supervisors read their neighbours directly)
    radio: RadioLink | None = None

    def __post_init__(self):
        if self.leader_share is not None and not 0.0 < self.leader_share < 1.0:
            raise ValueError(f"parameter set {self.name}: leader_share = {self.leader_share} must be in (0, 1)")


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
        if len({parameter_set.radio is None for parameter_set in self.parameter_sets}) > 1:
            raise ValueError(f"formation {self.name}: either every parameter set has a radio link or none")

    @property
    def has_radio(self) -> bool:
        """Whether each quad's supervisor hears its neighbours through a radio component."""
        return bool(self.parameter_sets) and self.parameter_sets[0].radio is not None


def watched(formation: "Formation", quad: Quad, parameter_set: ParameterSet) -> tuple[str, ...]:
    """The quads whose slots ``quad``'s supervisor uses in ``parameter_set`` (slot 1 first)."""
    if parameter_set.method == 0:
        return quad.watches
    if quad is formation.quads[0] and parameter_set.leader_share is None:
        return ()                                     # the leader keeps to its path
    return quad.neighbours


def barrier_share(formation: "Formation", quad: Quad, other: str, parameter_set: ParameterSet) -> float:
    """``quad``'s share of the barrier deficit of its pair with ``other`` (method 1): 1 when
    ``other`` does not watch back; else the leader's ``leader_share`` and its complement for the
    other quad of a pair with the leader, 1/2 between followers."""
    quads = {q.name: q for q in formation.quads}
    if quad.name not in watched(formation, quads[other], parameter_set):
        return 1.0
    leader = formation.quads[0].name
    if leader in (quad.name, other):
        return parameter_set.leader_share if quad.name == leader else 1.0 - parameter_set.leader_share
    return 0.5


PAPER_EXAMPLES = (
    ParameterSet("example1", supervisor_enabled=False),
    ParameterSet("example2", supervisor_enabled=True),
)

#: The paper's examples and the barrier filter on every wired slot (the same gains and start).
WITH_BARRIER = PAPER_EXAMPLES + (ParameterSet("cbf", supervisor_enabled=True, method=1),)

#: The paper's three-quad arrowhead, Fig. 1 and section V (Examples 1 and 2). As in the paper,
#: follower 2 evades follower 1 and, under the paper's rule, nobody watches the leader (under
#: the barrier filter, set ``cbf``, both followers watch each other and the leader, which keeps
#: to its path): the leader-follower slot distance
#: is sqrt(2) = 1.414 m < d* = 1.5 m, so a supervisor watching the leader would stay engaged in
#: the formation itself and never let it close (measured: follower 2's error stays ~2 m).
ARROWHEAD = Formation(
    name="arrowhead",
    description="Arogeti & Ailon, section V: three quads in an arrowhead on a 10 m circle",
    quads=(
        Quad("leader", (0.0, 0.0), (0.0, 0.0, -5.0)),
        Quad("follower1", (-1.0, 1.0), (12.0, 2.0, -5.0), barrier_watches=("leader", "follower2")),
        Quad("follower2", (-1.0, -1.0), (8.0, -1.0, -5.0), watches=("follower1",),
             barrier_watches=("leader",)),
    ),
    parameter_sets=WITH_BARRIER,
)

#: Six quads in a horizontal plane as in the paper's Fig. 3 (the paper gives no numbers for it).
#: Slots are 2 m apart in three ranks, so every slot distance (>= 2.83 m) exceeds d* = 1.5 m and
#: the supervisors can rest once the formation has formed; initial positions are scattered
#: around the circle's start so that paths cross.  Under the barrier filter (set ``cbf``) every
#: follower watches every other quad (five slots): the followers' pairs reciprocally, the leader,
#: which keeps to its path, with the whole responsibility.
SIX_QUAD = Formation(
    name="sixquad",
    description="Arogeti & Ailon, Fig. 3: six quads in three ranks on a 10 m circle",
    quads=(
        Quad("leader", (0.0, 0.0), (0.0, 0.0, -5.0)),
        Quad("follower1", (-2.0, 2.0), (12.0, 2.0, -5.0), watches=("leader",),
             barrier_watches=("follower2", "follower3", "follower4", "follower5")),
        Quad("follower2", (-2.0, -2.0), (8.0, -1.0, -5.0), watches=("follower1", "leader"),
             barrier_watches=("follower3", "follower4", "follower5")),
        Quad("follower3", (-4.0, 4.0), (6.0, 3.0, -5.0), watches=("follower1",),
             barrier_watches=("leader", "follower2", "follower4", "follower5")),
        Quad("follower4", (-4.0, 0.0), (13.0, -3.0, -5.0), watches=("follower1", "follower2"),
             barrier_watches=("leader", "follower3", "follower5")),
        Quad("follower5", (-4.0, -4.0), (9.0, -4.0, -5.0), watches=("follower2", "follower4"),
             barrier_watches=("leader", "follower1", "follower3")),
    ),
    parameter_sets=WITH_BARRIER,
)


#: Slot layouts of :func:`generate_formation`.
LAYOUTS = ("grid", "vee", "ring", "disc")
#: The most quads of a generated formation: 4000 components, written in 9 s with 230 MB
#: (``quadfmi formation --quads 1000``, load 9.5 on 2 cores); 10000 quads took 2 minutes and 2 GB,
#: for a system no run on one machine would step in useful time.
MAX_QUADS = 1000
#: The largest slot spacing (m): far beyond any formation of one leader path, and small enough
#: that the squared distances the supervisors and the summary compute stay finite.
MAX_SPACING = 1000.0


def ring_offsets(n_quads: int, spacing: float) -> list[tuple[float, float]]:
    """The leader at the centre, the followers evenly on a circle: neighbours ``spacing`` apart
    (the chord) from seven quads on, the radius ``spacing`` below."""
    followers = n_quads - 1
    radius = spacing / (2.0 * math.sin(math.pi / followers)) if followers >= 6 else spacing
    return [(0.0, 0.0)] + [(radius * math.cos(2.0 * math.pi * k / followers),
                            radius * math.sin(2.0 * math.pi * k / followers)) for k in range(followers)]


def disc_offsets(n_quads: int, spacing: float) -> list[tuple[float, float]]:
    """The leader at the centre, the followers on rings ``spacing`` apart, ring ``k`` holding the
    most slots whose chord is at least ``spacing`` (6 on the first), the last ring's spread evenly."""
    offsets = [(0.0, 0.0)]
    ring = 1
    while len(offsets) < n_quads:
        most = math.floor(math.pi / math.asin(1.0 / (2 * ring)) + 1e-9)
        slots = min(most, n_quads - len(offsets))
        radius = ring * spacing
        offsets += [(radius * math.cos(2.0 * math.pi * j / slots), radius * math.sin(2.0 * math.pi * j / slots))
                    for j in range(slots)]
        ring += 1
    return offsets


def slot_offsets(n_quads: int, layout: str = "grid", spacing: float = 2.0) -> list[tuple[float, float]]:
    """Slot offsets ``(xi_i, gamma_i)`` of eq. (15) for ``n_quads`` quads, the leader's first.

    ``grid``: ranks of ``ceil(sqrt(n))`` slots, ``spacing`` apart, behind the leader, which flies
    in the middle of the front rank. ``vee``: the leader at the tip, followers alternately on the
    right and left arm, rank ``r`` at ``(-r spacing, -+r spacing)`` (with ``spacing = 1`` and three
    quads, the paper's arrowhead). ``ring`` and ``disc``: :func:`ring_offsets`, :func:`disc_offsets`.
    After the leader, slots are listed nearest to it first.
    """
    if not 1 <= n_quads <= MAX_QUADS:
        raise ValueError(f"quads = {n_quads}: a formation needs at least one quad and has at most "
                         f"{MAX_QUADS} ({4 * MAX_QUADS} components)")
    if not (math.isfinite(spacing) and 0.0 < spacing <= MAX_SPACING):
        raise ValueError(f"spacing = {spacing} m: the slot spacing must be a positive number of at most "
                         f"{MAX_SPACING:g} m")
    if layout == "vee":
        return [(0.0, 0.0)] + [(-spacing * ((k + 1) // 2), spacing * ((k + 1) // 2) * (1 if k % 2 else -1))
                               for k in range(1, n_quads)]
    if layout in ("ring", "disc"):
        return (ring_offsets if layout == "ring" else disc_offsets)(n_quads, spacing)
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
                       path: dict | None = None, barrier_watch: int = 0,
                       description: str | None = None, leader_share: float | None = None,
                       supervised_first: bool = True) -> Formation:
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
    start : {"mirrored", "slots", "swapped"}
        Initial positions: ``slots`` puts every quad on its slot at ``t = 0`` (the formation has
        formed); ``mirrored`` reflects every follower's slot through the leader's (ahead of it
        instead of behind), so that the followers cross the formation to reach their slots;
        ``swapped`` reflects every slot across the formation's centre line (``gamma`` about its
        mean), so that the quads left and right of it swap sides head on.
    name : str, optional
        Formation name (default ``<layout><n_quads>``).
    path : dict, optional
        Leader-path parameters of the reference FMU (default: the paper's circle).
    barrier_watch : int
        When > 0, every follower's slots are filled up to this many with the nearest further
        slots among all quads (the leader included; at most :data:`SUPERVISOR_NEIGHBOUR_SLOTS`),
        and the set ``cbf`` (the barrier filter on all of them) is added.  The leader keeps to
        its path: its followers take the whole responsibility towards it.
    description : str, optional
        The system's description (default: what the arguments say).
    leader_share : float, optional
        With ``barrier_watch``: the leader yields in set ``cbf``: it watches its
        ``barrier_watch`` nearest slots too and takes this share of each pair's deficit (its
        followers the rest, :func:`barrier_share`).
    supervised_first : bool
        The parameter sets in the order ``example2``, ``example1`` (the default: a run of the
        system with its defaults is supervised), or ``example1`` first (the committed crossing's
        order, kept).

    Returns
    -------
    Formation
        With the parameter sets ``example2`` (supervisors on, the paper's d*, k1, k2) and
        ``example1`` (off), then ``cbf`` with ``barrier_watch``.
    """
    for what, count in (("watch", watch), ("barrier_watch", barrier_watch)):
        if not 0 <= count <= SUPERVISOR_NEIGHBOUR_SLOTS:
            raise ValueError(f"{what} = {count}: the supervisor has {SUPERVISOR_NEIGHBOUR_SLOTS} neighbour slots")
    if start not in ("mirrored", "slots", "swapped"):
        raise ValueError(f"unknown start {start!r} (mirrored, slots or swapped)")
    path = dict(PAPER_CIRCLE if path is None else path)
    offsets = slot_offsets(n_quads, layout, spacing)
    leader_start, heading = _path_start(path)
    c, s = math.cos(heading), math.sin(heading)
    sign = -1.0 if start == "mirrored" else 1.0
    centre = sum(gamma for _, gamma in offsets) / n_quads
    quads = []
    for i, (xi, gamma) in enumerate(offsets):
        dx, dy = sign * xi, (2.0 * centre - gamma if start == "swapped" else sign * gamma)
        position = (leader_start[0] + c * dx - s * dy, leader_start[1] + s * dx + c * dy, path["altitude"])
        nearest = sorted((j for j in range(n_quads) if j != i),
                         key=lambda j: (math.dist(offsets[i], offsets[j]), j))
        earlier = [j for j in nearest if j < i][:watch]
        leads = leader_share is not None or i
        further = [j for j in nearest if j not in earlier][:max(barrier_watch - len(earlier), 0) if leads else 0]
        quad_name = lambda j: "leader" if j == 0 else f"follower{j}"
        quads.append(Quad(quad_name(i), (xi, gamma), position, watches=tuple(map(quad_name, earlier)),
                          barrier_watches=tuple(map(quad_name, further))))
    text = (f"{n_quads} quads in a {layout} {spacing:g} m apart, {start} start, each supervisor "
            f"watching its {watch} nearest earlier slots")
    if barrier_watch:
        text += f" (the barrier filter: its {barrier_watch} nearest slots)"
    sets = PAPER_EXAMPLES[::-1] if supervised_first else PAPER_EXAMPLES
    if barrier_watch:
        sets += (ParameterSet("cbf", supervisor_enabled=True, method=1, leader_share=leader_share),)
    return Formation(name=name or f"{layout}{n_quads}", description=description or text,
                     quads=tuple(quads), parameter_sets=sets, path=path)


def _path_start(path: dict) -> tuple[tuple[float, float], float]:
    """The leader reference's position and heading at ``t = 0`` (eq. 14), by the reference law."""
    from quadfmi.laws.reference import PathParameters, slot_reference

    names = PathParameters.__slots__
    reference = slot_reference(PathParameters(**{k: path[k] for k in names if k in path}), 0.0)
    return (reference[0], reference[1]), reference[15]


def crossing_formation(stagger: float = 0.15, leader_share: float | None = 0.5) -> Formation:
    """The crossing scenario: four quads in a 2 m square on a straight line at 1 m/s, starting
    with left and right swapped (``start="swapped"``), so that two pairs meet head on.

    ``stagger`` moves the quads of each meeting pair ``±stagger`` along the track, so that they
    meet slightly off the line of centres: without supervision they still pass within 0.25 m of
    each other (measured: 0.205 m for both pairs at t = 3.0 s), and a barrier filter, whose
    correction lies along the line of centres, is not left in the symmetric deadlock of an exact
    head-on meeting.  Sets ``example1``, ``example2``, ``cbf`` (every quad watches the three
    others; the leader, meeting follower 1 nearly head on, yields with ``leader_share`` of each
    pair's deficit, see :func:`generate_formation`).
    """
    formation = generate_formation(
        4, "grid", 2.0, watch=2, start="swapped", barrier_watch=3, name="crossing", leader_share=leader_share,
        supervised_first=False,
        path={"path": 1, "start_x": 0.0, "start_y": 0.0, "speed_x": 1.0, "speed_y": 0.0, "altitude": -5.0},
        description="Four quads in a 2 m square on a straight line, left and right swapped at the "
                    f"start (staggered {stagger:g} m along the track): two pairs meet nearly head on")
    # the path runs along x: quads 0 and 2 (left of the centre line in their rank) move ahead
    quads = tuple(replace(q, initial_position=(q.initial_position[0] + (stagger if k % 2 == 0 else -stagger),
                                               *q.initial_position[1:]))
                  for k, q in enumerate(formation.quads))
    return replace(formation, quads=quads)


def with_radio(formation: Formation, links=RADIO_LINKS, name: str | None = None) -> Formation:
    """``formation`` with a radio between each quad and its supervisor's neighbour inputs: a set
    ``<set>-<link>`` per supervised set (and ``cbf``'s age-aware twin ``agecbf``, ``method = 2``)
    and link (e.g. ``agecbf-100ms-burst30``); named ``<name>-radio`` by default."""
    supervised = [p for p in formation.parameter_sets if p.supervisor_enabled]
    supervised += [replace(p, name=f"age{p.name}", method=2) for p in supervised if p.method == 1]
    sets = tuple(replace(p, name=f"{p.name}-{link.name}", radio=link) for p in supervised for link in links)
    return replace(formation, name=name or f"{formation.name}-radio", parameter_sets=sets,
                   description=f"{formation.description}; the neighbours heard over a radio")


def latency_steps(link: RadioLink, step: float) -> dict[str, int]:
    """The link's latency and packet period in whole steps of ``step`` (a ValueError when either
    is not a whole number of at least one step)."""
    counts = {}
    for what in ("latency", "period"):
        seconds = getattr(link, what)
        count = round(seconds / step)
        if count < 1 or abs(count * step - seconds) > 1e-9 * max(seconds, step):
            raise ValueError(f"radio link {link.name}: {what} = {seconds} s is not a whole number "
                             f"(>= 1) of steps of {step} s")
        counts[what] = count
    return counts


CROSSING = crossing_formation()

FORMATIONS = (ARROWHEAD, SIX_QUAD, CROSSING, with_radio(ARROWHEAD), with_radio(CROSSING))
