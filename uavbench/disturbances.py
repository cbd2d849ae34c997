"""A scenario's optional ``disturbances:`` section (SPEC 10), strictly validated.

Every part is off unless named; with none named a scenario is the paper's static,
perfectly known world and every result is bit-for-bit that of SPEC 1-9. ::

    disturbances:
      wind: {mean_mps: [3, 0], gust_sigma_mps: 1.0, gust_tau_s: 5.0}
      gps: {sigma_m: 5.0}                        # per axis, on what controllers see
      mobility: {speed_mps: 1.5, memory: 0.9}     # Gauss-Markov walking users
      activity: {off_fraction: 0.2, mean_off_slots: 10}
      popup_threat: {center: [3000, 800], radius_m: 150, slot: 30}
      moving_threat: {center: [2000, 800], radius_m: 100, slot: 1, velocity_mps: [2, 0],
                      growth_mps: 5}             # SPEC 11: a zone that moves and grows
      compute: {preset: stm32h7}                 # or {flops_per_s: 1.0e9}
      failure: {uav: 1, slot: 30}                # SPEC 11; or a list of such mappings
      sensing: {radius_m: 600}                   # SPEC 11: what the controllers observe

* **wind**: mean vector plus Ornstein-Uhlenbeck gusts per axis (stationary std
  ``gust_sigma_mps``, time constant ``gust_tau_s``), constant within a slot. A UAV
  commands an air velocity; it moves by (air velocity + wind) x slot; propulsion and
  the speed limit use the airspeed (:mod:`uavbench.sim`).
* **gps**: controllers see each position plus N(0, sigma^2) per axis, drawn afresh
  each slot; scoring uses the true positions.
* **mobility**: users walk with a Gauss-Markov velocity (per axis,
  v_t = a v_(t-1) + sqrt(1 - a^2) s e_t with ``a = memory`` and s = speed / sqrt(2),
  so the RMS speed is ``speed_mps``). A step that would leave the area or cross a
  threat's edge (r_n, no margin) is not taken and that velocity is reversed: users
  outside threats stay outside, users trapped inside stay trapped.
* **activity**: each user is a two-state Markov chain, on -> off with probability
  p and off -> on with probability q = 1 / ``mean_off_slots`` per slot, p chosen so
  that the stationary off share is ``off_fraction`` (so p <= 1 needs ``off_fraction``
  <= ``mean_off_slots`` / (1 + ``mean_off_slots``)); the first slot is drawn from
  that stationary law. Only active users count for rates, coverage and R_min.
* **popup_threat**: a zone known to every controller from slot ``slot`` (2..T; one in
  force from slot 1 is a scenario threat) on;
  the safety check counts it from that slot (with the scenario's d_safe margin).
* **moving_threat** (SPEC 11): a zone that exists from slot ``slot`` (1..T) on, its
  centre moving at ``velocity_mps`` and its radius growing at ``growth_mps`` (a spreading
  fire, a drifting plume); the safety check and the controllers see its disc of each
  slot, never a later one.
* **drift** (SPEC 11): a list of ``{hotspot, route, speed_mps}``: hotspot ``hotspot``'s
  users keep their offsets from its centre, which moves from slot 1 along ``route`` at
  ``speed_mps`` and stops at the route's end; a user pushed outside the area stays at
  its edge.
* **bursts** (SPEC 11): a list of ``{slot, hotspot, share, arrive}``: the first
  ``ceil(share n_h)`` users of the hotspot arrive at ``slot`` (absent before) or leave
  then (``arrive: false``, absent from it on); an absent user counts in neither the rate
  constraint nor the sum rate, like a switched-off one.
* **failure** (SPEC 11): UAV ``uav`` (0-based) fails at slot ``slot`` (2..T) and stays
  down: from then on it serves no one, draws no power and is out of every check
  (:mod:`uavbench.failure`); a list fails several UAVs, each once. The UAV index is checked
  against ``uavs.count`` (or ``uavs.max`` for an ``auto`` fleet) at load and against the
  run's fleet when the world is made.
* **sensing** (SPEC 11): a controller observes only the users and threats within
  ``radius_m`` of some live UAV's measured position (:func:`uavbench.closedloop.observe`);
  like GPS noise it changes what controllers see, never the world scored.
* **compute**: the onboard processor's rate, FLOP/s; a method's measured operations
  per decision become a decision delay ``d = ceil(ops / (rate x slot_s))`` slots
  (:func:`uavbench.closedloop.decision_delay`). Presets (:data:`COMPUTE_PRESETS`) are
  peak rates, so delays are optimistic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .fields import SCENARIO as F
from .fields import ScenarioError
from .geometry import inside_area

COMPUTE_PRESETS: dict[str, float] = {
    "jetson-orin-nano": 1.28e12,
    "stm32h7": 9.6e8,
}
"""Peak FP32 rates, FLOP/s: Jetson Orin Nano's GPU (1024 CUDA cores x 2 FLOP per FMA x
625 MHz) and an STM32H7 flight controller (one FMA per cycle at 480 MHz)."""


@dataclass(frozen=True)
class Wind:
    mean_mps: tuple[float, float] = (0.0, 0.0)
    """Mean wind vector (x, y), m/s."""
    gust_sigma_mps: float = 0.0
    """Stationary std of the Ornstein-Uhlenbeck gust per axis, m/s."""
    gust_tau_s: float = 5.0
    """Gust time constant, s."""


@dataclass(frozen=True)
class Gps:
    sigma_m: float = 0.0
    """Std of the position error per axis, m."""


@dataclass(frozen=True)
class Mobility:
    speed_mps: float = 1.5
    """RMS walking speed, m/s."""
    memory: float = 0.9
    """Gauss-Markov memory a in [0, 1): 0 is a fresh random velocity every slot."""


@dataclass(frozen=True)
class Activity:
    off_fraction: float = 0.2
    """Stationary share of switched-off users, in [0, 1)."""
    mean_off_slots: float = 10.0
    """Mean length of an off period, slots (>= 1)."""

    @property
    def p_off_to_on(self) -> float:
        """q: per-slot probability that an off user switches on."""
        return 1.0 / self.mean_off_slots

    @property
    def p_on_to_off(self) -> float:
        """p = q f / (1 - f), so that the stationary off share p / (p + q) is f."""
        f = self.off_fraction
        return self.p_off_to_on * f / (1.0 - f)


@dataclass(frozen=True)
class PopupThreat:
    center: tuple[float, float]
    """Centre, m."""
    radius_m: float
    """Radius r (the keep-out radius adds d_safe), m."""
    slot: int
    """First slot (2..T) in which the zone exists and every controller knows it."""


@dataclass(frozen=True)
class MovingThreat:
    """A threat zone that moves and grows (SPEC 11): at slot t >= ``slot`` its centre is
    ``center + velocity (t - slot) slot_s`` and its radius ``radius + growth (t - slot)
    slot_s``; before ``slot`` it does not exist."""

    center: tuple[float, float]
    """Centre in its first slot, m."""
    radius_m: float
    """Radius r in its first slot (the keep-out radius adds d_safe), m."""
    slot: int = 1
    """First slot (1..T) in which the zone exists."""
    velocity_mps: tuple[float, float] = (0.0, 0.0)
    """Velocity of its centre, m/s."""
    growth_mps: float = 0.0
    """Growth of its radius, m/s (>= 0)."""

    def discs(self, n_slots: int, slot_s: float):
        """(slots, centres (n, 2), radii (n,)) of slots ``slot``..T."""
        slots = np.arange(self.slot, n_slots + 1)
        elapsed_s = (slots - self.slot) * slot_s
        centers = np.asarray(self.center) + elapsed_s[:, None] * np.asarray(self.velocity_mps)
        return slots, centers, self.radius_m + self.growth_mps * elapsed_s


@dataclass(frozen=True)
class Drift:
    """A hotspot that moves along a route (SPEC 11): its users keep their offsets from
    the hotspot's centre, which leaves it at slot 1 for ``route`` at ``speed_mps`` and
    stops at the route's end (a shelter)."""

    hotspot: int
    """Index of the hotspot in ``users.hotspots``."""
    route: tuple[tuple[float, float], ...]
    """The points the centre passes through after its own, m."""
    speed_mps: float
    """Speed of the centre along the route, m/s."""


@dataclass(frozen=True)
class Burst:
    """Users of a hotspot that arrive or leave at a slot (SPEC 11): the first
    ``ceil(share n_h)`` users of hotspot ``hotspot`` are absent before ``slot``
    (``arrive``) or from ``slot`` on (leave); absent users count nowhere."""

    slot: int
    hotspot: int
    share: float
    arrive: bool


@dataclass(frozen=True)
class Failure:
    """UAV ``uav`` fails at slot ``slot`` and stays down (SPEC 11)."""

    uav: int
    """0-based index of the failing UAV."""
    slot: int
    """First slot (2..T) in which it is down."""
    where: str = field(default="disturbances.failure", compare=False)
    """Where it was written, for error messages."""


@dataclass(frozen=True)
class Sensing:
    radius_m: float
    """rho: a controller observes the users and threats within rho of a live UAV, m."""


@dataclass(frozen=True)
class Compute:
    flops_per_s: float
    """Onboard processor rate, FLOP/s."""
    preset: str | None = None
    """The preset it came from, if any."""


@dataclass(frozen=True)
class Disturbances:
    """The parsed ``disturbances:`` section; None = that disturbance is off."""

    wind: Wind | None = None
    gps: Gps | None = None
    mobility: Mobility | None = None
    activity: Activity | None = None
    popup_threat: PopupThreat | None = None
    moving_threat: MovingThreat | None = None
    drift: tuple[Drift, ...] | None = None
    bursts: tuple[Burst, ...] | None = None
    compute: Compute | None = None
    failure: tuple[Failure, ...] | None = None
    sensing: Sensing | None = None

    @property
    def world_is_static(self) -> bool:
        """True when neither users, threats nor the fleet change and no wind blows (the
        evaluator's plain path applies; a sensing radius changes only what is seen)."""
        return (
            self.wind is None
            and self.mobility is None
            and self.activity is None
            and (self.popup_threat is None)
            and (self.moving_threat is None)
            and self.drift is None
            and self.bursts is None
            and self.failure is None
        )

    @property
    def any(self) -> bool:
        """True when any disturbance is on."""
        seen_only = (self.gps, self.compute, self.sensing)  # change what is seen, not the world
        return not (self.world_is_static and all(x is None for x in seen_only))


NO_DISTURBANCES = Disturbances()

_SECTIONS = {
    "wind",
    "gps",
    "mobility",
    "activity",
    "popup_threat",
    "moving_threat",
    "drift",
    "bursts",
    "compute",
    "failure",
    "sensing",
}


def parse_disturbances(block, params) -> Disturbances:
    """Validate a ``disturbances:`` mapping against the scenario's ``params``; a
    :class:`~uavbench.scenario.ScenarioError` names the first bad field."""
    if block is None:
        return NO_DISTURBANCES
    F.keys(block, "disturbances", _SECTIONS)
    parts = {}
    for name, value in block.items():
        if value is None:
            continue
        where = f"disturbances.{name}"
        parts[name] = _PARSERS[name](value, where, params)
    for name in ("popup_threat", "moving_threat"):
        if name in parts and parts[name].slot > params.n_slots:
            raise ScenarioError(
                f"disturbances.{name}.slot must be <= T = {params.n_slots}, got {parts[name].slot}"
            )
    return Disturbances(**parts)


def check_failure_fleet(d: Disturbances, n_uavs: int, fleet: str) -> None:
    """Each failure names a UAV of a fleet of ``n_uavs`` (``fleet`` says which fleet):
    a one-line :class:`~uavbench.scenario.ScenarioError` otherwise."""
    for f in d.failure or ():
        if f.uav >= n_uavs:
            raise ScenarioError(
                f"{f.where}.uav = {f.uav} is not a UAV of {fleet} ({n_uavs} UAV(s), numbered "
                "from 0)"
            )


PLAUSIBLE_DISTURBANCES = {
    "wind.mean_mps": 60.0,
    "wind.gust_sigma_mps": 30.0,
    "gps.sigma_m": 1000.0,
    "mobility.speed_mps": 60.0,
    "moving_threat.speed_mps": 60.0,
    "moving_threat.growth_mps": 60.0,
}
"""Plausible largest value of each disturbance size: wind up to hurricane force (60 m/s
mean speed, 30 m/s gusts), a position error of 1 km (no fix at all), users moving like
cars on a highway (60 m/s). Beyond them the numbers overflow the model (a wind of 1e300
m/s made an infinite propulsion power), so a scenario is refused unless it sets
``allow_unphysical: true``."""


def check_plausible_disturbances(d: Disturbances) -> None:
    """Raise ``ValueError`` naming the first disturbance size above
    :data:`PLAUSIBLE_DISTURBANCES`."""
    sizes = {
        "wind.mean_mps": None if d.wind is None else math.hypot(*d.wind.mean_mps),
        "wind.gust_sigma_mps": None if d.wind is None else d.wind.gust_sigma_mps,
        "gps.sigma_m": None if d.gps is None else d.gps.sigma_m,
        "mobility.speed_mps": None if d.mobility is None else d.mobility.speed_mps,
        "moving_threat.speed_mps": None
        if d.moving_threat is None
        else math.hypot(*d.moving_threat.velocity_mps),
        "moving_threat.growth_mps": None if d.moving_threat is None else d.moving_threat.growth_mps,
    }
    for name, most in PLAUSIBLE_DISTURBANCES.items():
        value = sizes[name]
        if value is not None and value > most:
            raise ValueError(
                f"disturbances.{name} = {value:g} is above its plausible largest value "
                f"{most:g}; set allow_unphysical: true in the scenario to run it anyway"
            )


def _wind(block, where, params) -> Wind:
    F.keys(block, where, {"mean_mps", "gust_sigma_mps", "gust_tau_s"})
    d = Wind()
    mean = F.point(block.get("mean_mps", list(d.mean_mps)), f"{where}.mean_mps")
    return Wind(
        mean_mps=mean,
        gust_sigma_mps=F.num(block.get("gust_sigma_mps", 0.0), f"{where}.gust_sigma_mps", 0.0),
        gust_tau_s=F.num(block.get("gust_tau_s", d.gust_tau_s), f"{where}.gust_tau_s", 0.0, True),
    )


def _gps(block, where, params) -> Gps:
    F.keys(block, where, {"sigma_m"}, required={"sigma_m"})
    return Gps(sigma_m=F.num(block["sigma_m"], f"{where}.sigma_m", 0.0))


def _mobility(block, where, params) -> Mobility:
    F.keys(block, where, {"speed_mps", "memory"})
    d = Mobility()
    memory = F.num(block.get("memory", d.memory), f"{where}.memory", 0.0)
    if memory >= 1.0:
        raise ScenarioError(f"{where}.memory must be < 1, got {memory:g}")
    return Mobility(F.num(block.get("speed_mps", d.speed_mps), f"{where}.speed_mps", 0.0), memory)


def _activity(block, where, params) -> Activity:
    F.keys(block, where, {"off_fraction", "mean_off_slots"})
    d = Activity()
    off = F.num(block.get("off_fraction", d.off_fraction), f"{where}.off_fraction", 0.0)
    if off >= 1.0:
        raise ScenarioError(f"{where}.off_fraction must be < 1, got {off:g}")
    mean_off = F.num(block.get("mean_off_slots", d.mean_off_slots), f"{where}.mean_off_slots", 1.0)
    most = mean_off / (1.0 + mean_off)  # p = q f / (1 - f) <= 1, q = 1 / mean_off
    if off > most:
        raise ScenarioError(
            f"{where}.off_fraction {off:g} is out of reach with mean_off_slots {mean_off:g} "
            f"(the on -> off probability would exceed 1): at most {most:.4g}, or longer "
            "off periods"
        )
    return Activity(off, mean_off)


def _popup(block, where, params) -> PopupThreat:
    F.keys(block, where, {"center", "radius_m", "slot"}, required={"center", "radius_m", "slot"})
    center = F.point(block["center"], f"{where}.center")
    if not inside_area(center, params.area_m):
        raise ScenarioError(f"{where}.center {center} is outside the area {params.area_m}")
    radius = F.num(block["radius_m"], f"{where}.radius_m", 0.0, strict=True)
    slot = F.integer(block["slot"], f"{where}.slot", minimum=1)
    if slot == 1:
        raise ScenarioError(
            f"{where}.slot must be >= 2: a threat in force from slot 1 is no pop-up; "
            "put it in the scenario's threats"
        )
    return PopupThreat(center, radius, slot)


def _moving(block, where, params) -> MovingThreat:
    F.keys(
        block,
        where,
        {"center", "radius_m", "slot", "velocity_mps", "growth_mps"},
        required={"center", "radius_m"},
    )
    center = F.point(block["center"], f"{where}.center")
    if not inside_area(center, params.area_m):
        raise ScenarioError(f"{where}.center {center} is outside the area {params.area_m}")
    return MovingThreat(
        center=center,
        radius_m=F.num(block["radius_m"], f"{where}.radius_m", 0.0, strict=True),
        slot=F.integer(block.get("slot", 1), f"{where}.slot", minimum=1),
        velocity_mps=F.point(block.get("velocity_mps", [0.0, 0.0]), f"{where}.velocity_mps"),
        growth_mps=F.num(block.get("growth_mps", 0.0), f"{where}.growth_mps", 0.0),
    )


def _entries(block, where: str) -> list:
    if not isinstance(block, list) or not block:
        raise ScenarioError(f"{where} must be a non-empty list of mappings")
    return block


def _drift(block, where, params) -> tuple[Drift, ...]:
    out = []
    for i, item in enumerate(_entries(block, where)):
        at = f"{where}[{i}]"
        F.keys(item, at, {"hotspot", "route", "speed_mps"}, required={"hotspot", "route"})
        route = item["route"]
        if not isinstance(route, list) or not route:
            raise ScenarioError(f"{at}.route must be a non-empty list of [x, y]")
        points = tuple(F.point(pt, f"{at}.route[{j}]") for j, pt in enumerate(route))
        for j, pt in enumerate(points):
            if not inside_area(pt, params.area_m):
                raise ScenarioError(f"{at}.route[{j}] {pt} is outside the area {params.area_m}")
        out.append(
            Drift(
                hotspot=F.integer(item["hotspot"], f"{at}.hotspot", minimum=0),
                route=points,
                speed_mps=F.num(item.get("speed_mps", 1.5), f"{at}.speed_mps", 0.0),
            )
        )
    return tuple(out)


def _bursts(block, where, params) -> tuple[Burst, ...]:
    out = []
    for i, item in enumerate(_entries(block, where)):
        at = f"{where}[{i}]"
        F.keys(item, at, {"slot", "hotspot", "share", "arrive"}, required={"slot", "hotspot"})
        share = F.num(item.get("share", 0.5), f"{at}.share", 0.0, strict=True)
        if share > 1.0:
            raise ScenarioError(f"{at}.share must be <= 1, got {share:g}")
        arrive = item.get("arrive", True)
        if not isinstance(arrive, bool):
            raise ScenarioError(f"{at}.arrive must be true (arrivals) or false (departures)")
        slot = F.integer(item["slot"], f"{at}.slot", minimum=2)
        if slot > params.n_slots:
            raise ScenarioError(f"{at}.slot must be <= T = {params.n_slots}, got {slot}")
        out.append(
            Burst(slot, F.integer(item["hotspot"], f"{at}.hotspot", minimum=0), share, arrive)
        )
    return tuple(out)


def _failure(block, where, params) -> tuple[Failure, ...]:
    items = [(block, where)] if isinstance(block, dict) else None
    if items is None:
        items = [(item, f"{where}[{i}]") for i, item in enumerate(_entries(block, where))]
    out, seen = [], set()
    for item, at in items:
        F.keys(item, at, {"uav", "slot"}, required={"uav", "slot"})
        uav = F.integer(item["uav"], f"{at}.uav", minimum=0)
        slot = F.integer(item["slot"], f"{at}.slot", minimum=1)
        if slot == 1:
            raise ScenarioError(
                f"{at}.slot must be >= 2: a UAV down from slot 1 is no failure; fly a smaller fleet"
            )
        if slot > params.n_slots:
            raise ScenarioError(f"{at}.slot must be <= T = {params.n_slots}, got {slot}")
        if uav in seen:
            raise ScenarioError(f"{at}.uav = {uav} fails twice; a UAV fails once")
        seen.add(uav)
        out.append(Failure(uav, slot, at))
    return tuple(out)


def _sensing(block, where, params) -> Sensing:
    F.keys(block, where, {"radius_m"}, required={"radius_m"})
    return Sensing(F.num(block["radius_m"], f"{where}.radius_m", 0.0, strict=True))


def _compute(block, where, params) -> Compute:
    F.keys(block, where, {"preset", "flops_per_s"})
    if ("preset" in block) == ("flops_per_s" in block):
        raise ScenarioError(f"{where}: give exactly one of preset, flops_per_s")
    if "preset" in block:
        name = F.string(block["preset"], f"{where}.preset")
        if name not in COMPUTE_PRESETS:
            raise ScenarioError(
                f"{where}.preset must be one of {sorted(COMPUTE_PRESETS)}, got {name!r}"
            )
        return Compute(COMPUTE_PRESETS[name], name)
    return Compute(F.num(block["flops_per_s"], f"{where}.flops_per_s", 0.0, strict=True))


_PARSERS = {
    "wind": _wind,
    "gps": _gps,
    "mobility": _mobility,
    "activity": _activity,
    "popup_threat": _popup,
    "moving_threat": _moving,
    "drift": _drift,
    "bursts": _bursts,
    "compute": _compute,
    "failure": _failure,
    "sensing": _sensing,
}
