"""Generated instances (docs/model.md, "Generated instances", SPEC 11): a seeded
generator of scenario files with named difficulty knobs.

``generate(family, seed, knobs)`` returns a scenario mapping that the strict loader
accepts, and :func:`instance_text` its YAML, byte for byte the same for the same family,
knobs and seed (the numbers are rounded before they are written). The YAML is the
instance: running it never needs the generator; its ``generator:`` block records the
family, seed and knobs it came from.

A *family* is a set of knob defaults (:data:`FAMILIES`): ``static`` has no dynamics;
``walking``, ``windy``, ``popup`` and ``storm`` switch on the per-slot world of SPEC 10
(walking and on/off users, wind, a pop-up threat); generator version 2's
``spreading``, ``evacuation`` and ``surge`` that of SPEC 11 (a growing zone, hotspots
drifting to shelters, arrivals), with 1 s slots; generator version 3's ``failure`` (the
busiest UAV fails half-way) and ``myopic`` (controllers that see only near their UAVs,
while two hotspots evacuate) the rest of SPEC 11. An instance with every version-2
feature off (:data:`V2_OFF`) is written byte for byte as version 1 wrote it, and one with
every version-3 feature off (:data:`V3_OFF`) as version 2 wrote it.

Every knob (:data:`KNOBS`) has a documented range and is checked strictly; a knob
combination that would make an instance no method can serve (a launch point inside a
threat, threats that cannot be placed, a rate target no fleet of Algorithm 2 reaches)
is a :class:`GeneratorError` naming it, never a file.

The steps, all drawn from ``SeedSequence([seed, GENERATOR_STREAM])``:

1. hotspot centres in the inner 70 % of the square area, at least 2.5 spreads apart;
   their sizes from a Dirichlet draw whose concentration ``uneven`` sets (0: equal);
2. threats over a hotspot, between two, away from all, or anywhere (``threat_place``),
   their keep-out discs clear of the launch point;
3. R_min: ``rate_tightness`` times the smallest *edge rate*, the rate a user two
   spreads from its hotspot's centre gets from a UAV above the centre that shares its
   band and power equally among the hotspot's users (SPEC 2-3);
4. the fleet: Algorithm 2's minimum M (SPEC 8) plus ``fleet``; a smaller fleet that the
   certified bound proves cannot serve every user is refused;
5. the dynamics of the family (SPEC 10 ``disturbances:``), then version 2's (SPEC 11),
   drawn after them, then version 3's (a failure and a sensing radius, which draw
   nothing): UAV failure at slot max(2, ceil(``fail_slot_frac`` T)) of the UAV with the
   largest cluster in the TAKM deployment every method starts from (seed 0; ties to the
   lowest index), so the failure orphans the most users.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import yaml

from .bounds import BoundSettings, ee_upper_bounds
from .channel import best_rate_bps, channel_gain, rate_bps
from .deploy import DeploymentError, deploy
from .params import SystemParams
from .scenario import ScenarioError, build_scenario

GENERATOR_VERSION = 3
"""Bumped whenever the same family, knobs and seed would give other bytes; an instance
records the lowest version that writes it (:data:`V2_OFF`)."""
GENERATOR_STREAM = 0x6E4E
"""Second entropy word of the generator's seed sequence (apart from worlds and methods)."""
LAUNCH_CLEARANCE_M = 50.0
"""Least distance from the launch point to any keep-out disc, m."""
MAX_UAVS = 20


class GeneratorError(ValueError):
    """A family, knob or knob combination the generator refuses."""


@dataclass(frozen=True)
class Knob:
    """One difficulty knob: its default, its range (or choices), what it sets."""

    name: str
    default: Any
    low: float | None = None
    high: float | None = None
    choices: tuple = ()
    integer: bool = False
    doc: str = ""

    def check(self, value: Any) -> Any:
        """``value`` as the knob's type, or :class:`GeneratorError` naming the knob."""
        if self.choices:
            if value not in self.choices:
                raise GeneratorError(
                    f"knob {self.name} = {value!r} is not one of {', '.join(self.choices)}"
                )
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise GeneratorError(f"knob {self.name} must be a number, got {value!r}")
        if self.integer and not float(value).is_integer():
            raise GeneratorError(f"knob {self.name} must be an integer, got {value!r}")
        if not (math.isfinite(value) and self.low <= value <= self.high):
            raise GeneratorError(
                f"knob {self.name} = {value:g} is outside its range [{self.low:g}, {self.high:g}]"
            )
        return int(value) if self.integer else float(value)

    def range_text(self) -> str:
        if self.choices:
            return " | ".join(self.choices)
        return f"{self.low:g} .. {self.high:g}" + (" (integer)" if self.integer else "")


KNOBS: dict[str, Knob] = {
    k.name: k
    for k in (
        Knob("users", 300, 20, 2000, integer=True, doc="K, the ground users"),
        Knob("hotspots", 4, 1, 8, integer=True, doc="hotspots the users gather in"),
        Knob("spread_m", 250.0, 50.0, 800.0, doc="standard deviation of a hotspot, m"),
        Knob("uneven", 0.5, 0.0, 1.0, doc="how uneven the hotspot sizes are (0: equal)"),
        Knob("area_m", 4000.0, 1000.0, 10000.0, doc="side of the square area, m"),
        Knob("altitude_m", 300.0, 50.0, 500.0, doc="the UAVs' altitude H, m"),
        Knob("threats", 2, 0, 6, integer=True, doc="threat zones"),
        Knob("threat_radius_m", 500.0, 100.0, 1500.0, doc="radius of each threat zone, m"),
        Knob(
            "threat_place",
            "between",
            choices=("over", "between", "away", "random"),
            doc="threats over a hotspot, between two, away from all, or anywhere",
        ),
        Knob("rate_tightness", 0.5, 0.05, 1.0, doc="R_min over the smallest edge rate (step 3)"),
        Knob("fleet", 0, -2, 3, integer=True, doc="UAVs beyond Algorithm 2's minimum"),
        Knob("slots", 40, 10, 200, integer=True, doc="T, slots per episode (0.3 s each)"),
        Knob("user_speed_mps", 0.0, 0.0, 10.0, doc="walking speed of the users, m/s"),
        Knob("off_fraction", 0.0, 0.0, 0.5, doc="share of users switched off at a time"),
        Knob("wind_mps", 0.0, 0.0, 15.0, doc="mean wind speed (gusts a quarter of it), m/s"),
        Knob(
            "popup",
            "none",
            choices=("none", "over", "between", "away"),
            doc="a threat appearing mid-episode over a hotspot, between two, or away",
        ),
        Knob("popup_radius_m", 150.0, 50.0, 800.0, doc="radius of the pop-up threat, m"),
        # generator version 2 (SPEC 11); written only when one of V2_OFF is on
        Knob("slot_s", 0.3, 0.1, 3.0, doc="the slot length, s (longer: more happens per episode)"),
        Knob(
            "spread_threat",
            "none",
            choices=("none", "over", "between", "away"),
            doc="a growing, moving threat from slot 1 over a hotspot, between two, or away",
        ),
        Knob("spread_radius_m", 100.0, 50.0, 800.0, doc="its radius in slot 1, m"),
        Knob("spread_growth_mps", 6.0, 0.0, 30.0, doc="its radius growth, m/s"),
        Knob("spread_speed_mps", 0.0, 0.0, 20.0, doc="its speed, a random heading, m/s"),
        Knob("drift_hotspots", 0, 0, 8, integer=True, doc="the largest hotspots that evacuate"),
        Knob("drift_speed_mps", 3.0, 0.1, 15.0, doc="their speed to a shelter, m/s"),
        Knob(
            "burst",
            "none",
            choices=("none", "arrive", "leave"),
            doc="a share of the largest hotspot arrives or leaves between T/3 and T/2",
        ),
        Knob("burst_share", 0.5, 0.05, 1.0, doc="the share that arrives or leaves"),
        # generator version 3 (SPEC 11); written only when one of V3_OFF is on
        Knob(
            "fail_slot_frac",
            0.0,
            0.0,
            0.9,
            doc="the busiest UAV fails at this fraction of T (0: no failure)",
        ),
        Knob(
            "sensing_radius_m",
            0.0,
            0.0,
            20000.0,
            doc="controllers see users and threats only this near a UAV, m (0: everything)",
        ),
    )
}
"""Every knob with its default and range (docs/hard.md)."""
V2_OFF: dict[str, Any] = {
    "slot_s": 0.3,
    "spread_threat": "none",
    "drift_hotspots": 0,
    "burst": "none",
}
"""The knobs of generator version 2 at which its features are off: an instance with all of
them off is written as version 1 wrote it (its knobs block without the version-2 knobs),
so a version-1 pool is written again byte for byte."""
V3_OFF: dict[str, Any] = {"fail_slot_frac": 0.0, "sensing_radius_m": 0.0}
"""The knobs of generator version 3 at which its features are off: an instance with all of
them off is written as version 2 (or, with version 2's off too, version 1) wrote it."""
V2_KNOBS = tuple(list(KNOBS)[list(KNOBS).index("slot_s") : list(KNOBS).index("fail_slot_frac")])
V3_KNOBS = tuple(list(KNOBS)[list(KNOBS).index("fail_slot_frac") :])

FAMILIES: dict[str, dict[str, Any]] = {
    "static": {},
    "walking": {"user_speed_mps": 1.5, "off_fraction": 0.1},
    "windy": {"wind_mps": 8.0},
    "popup": {"popup": "over"},
    "storm": {"user_speed_mps": 1.5, "off_fraction": 0.1, "wind_mps": 8.0, "popup": "over"},
    "spreading": {"spread_threat": "over", "slot_s": 1.0},
    "evacuation": {"drift_hotspots": 2, "drift_speed_mps": 5.0, "slot_s": 1.0},
    "surge": {"burst": "arrive", "slot_s": 1.0},
    "failure": {"fail_slot_frac": 0.5, "slot_s": 1.0},
    "myopic": {
        "sensing_radius_m": 800.0,
        "drift_hotspots": 2,
        "drift_speed_mps": 5.0,
        "slot_s": 1.0,
    },
}
"""Each family's knob defaults over :data:`KNOBS`'."""


def resolve_knobs(family: str, knobs: dict[str, Any] | None = None) -> dict[str, Any]:
    """The family's defaults with ``knobs`` over them, each checked; one-line
    :class:`GeneratorError` for an unknown family or knob or a value out of range."""
    if family not in FAMILIES:
        raise GeneratorError(f"unknown family {family!r}; families: {', '.join(FAMILIES)}")
    out = {name: k.default for name, k in KNOBS.items()} | FAMILIES[family]
    for name, value in (knobs or {}).items():
        if name not in KNOBS:
            raise GeneratorError(f"unknown knob {name!r}; knobs: {', '.join(KNOBS)}")
        out[name] = value
    out = {name: KNOBS[name].check(value) for name, value in out.items()}
    if out["drift_hotspots"] > out["hotspots"]:
        raise GeneratorError(
            f"drift_hotspots = {out['drift_hotspots']} is more than hotspots = {out['hotspots']}"
        )
    for knob in ("threat_place", "popup", "spread_threat"):
        if out[knob] == "between" and out["hotspots"] < 2:
            raise GeneratorError(f"{knob} = between needs hotspots >= 2, got {out['hotspots']}")
    return out


def generate(family: str, seed: int, knobs: dict[str, Any] | None = None) -> dict:
    """The scenario mapping of ``family`` at ``seed`` with ``knobs`` (module doc)."""
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**63:
        raise GeneratorError(f"seed must be an integer in [0, 2**63), got {seed!r}")
    k = resolve_knobs(family, knobs)
    rng = np.random.default_rng(np.random.SeedSequence([seed, GENERATOR_STREAM]))
    side = k["area_m"]
    centers, counts = _hotspots(k, rng)
    params = SystemParams(
        area_m=(0.0, side, 0.0, side), altitude_m=k["altitude_m"], slot_s=k["slot_s"]
    )
    threats = _place_discs(
        k["threats"], k["threat_radius_m"], k["threat_place"], centers, k, params, rng, "threats"
    )
    r_min = _rate_target(k, counts, params)
    raw = {
        "name": f"{family}-{seed}",
        "version": 1,
        "description": f"generated: family {family}, seed {seed}",
        "seed": int(rng.integers(2**31)),
        "area_m": {"x": [0.0, side], "y": [0.0, side]},
        "altitude_m": k["altitude_m"],
        "threats": [{"center": c, "radius_m": r} for c, r in threats],
        "users": {
            "hotspots": [
                {"center": _pt(c), "std_m": round(k["spread_m"], 1), "count": int(n)}
                for c, n in zip(centers, counts, strict=True)
            ]
        },
        "uavs": {"count": "auto", "max": MAX_UAVS, "launch": [0.0, 0.0]},
        "episode": {"slots": k["slots"], "slot_s": params.slot_s},
        "system": {"r_min_bps": r_min},
    }
    raw["uavs"]["count"] = _fleet(raw, k)
    disturbances = _dynamics(k, centers, threats, params, rng)
    v2 = any(k[name] != off for name, off in V2_OFF.items())
    v3 = any(k[name] != off for name, off in V3_OFF.items())
    if v2:
        disturbances |= _dynamics_v2(k, centers, counts, params, rng)
    if v3:
        disturbances |= _dynamics_v3(k, raw)
    if disturbances:
        raw["disturbances"] = disturbances
    later = () if v3 else V3_KNOBS if v2 else V2_KNOBS + V3_KNOBS  # knobs it cannot have
    raw["generator"] = {
        "family": family,
        "seed": seed,
        "version": 3 if v3 else 2 if v2 else 1,
        "knobs": {n: v for n, v in k.items() if n not in later},
    }
    _check_loads(raw)
    return raw


TRAIN_SEED_MIN = 2**62
"""The training range of generator seeds is [TRAIN_SEED_MIN, 2**63): learners train on
instances drawn there (:func:`training_instance`) and are scored on test instances, whose
seeds lie below it (the pool draws its seeds below 2**31, ``uavbench.pool.design``)."""
TRAIN_TRIES = 100
"""Seeds :func:`training_instance` tries before it gives up."""


def training_seed_error(seed) -> str | None:
    """Why ``seed`` (None: no training instance asked for) is not in the training range;
    None when it is."""
    if seed is None or (type(seed) is int and TRAIN_SEED_MIN <= seed < 2**63):
        return None
    return f"train_generator_seed must be in the training range [2**62, 2**63), got {seed!r}"


def training_instance(test_config: dict, seed: int) -> dict:
    """A training instance for the generated test instance whose scenario mapping is
    ``test_config``: the same family and knobs at the first generator seed from ``seed``
    on (in the training range) that the generator accepts (a refused draw is skipped, at
    most :data:`TRAIN_TRIES`). Its name says it is one: ``<test name>-train-<seed>``."""
    block = test_config.get("generator")
    name = test_config.get("name", "?")
    if not isinstance(block, dict):
        raise GeneratorError(
            f"{name} has no generator: block; only a generated instance has training instances"
        )
    if seed is None or training_seed_error(seed):
        raise GeneratorError(training_seed_error(seed) or "a training seed is needed, got None")
    last: GeneratorError | None = None
    for s in range(seed, min(seed + TRAIN_TRIES, 2**63)):
        try:
            raw = generate(block["family"], s, block["knobs"])
        except GeneratorError as exc:
            last = exc
            continue
        raw["name"] = f"{name}-train-{s}"
        return raw
    raise GeneratorError(
        f"{name}: no training instance in seeds {seed}..{seed + TRAIN_TRIES - 1}"
        f" (the last refusal: {last})"
    )


def instance_text(raw: dict) -> str:
    """The YAML of a generated mapping, deterministic (same mapping, same bytes)."""
    g = raw["generator"]
    defaults = resolve_knobs(g["family"])
    changed = {n: v for n, v in g["knobs"].items() if v != defaults[n]}
    sets = "".join(f" --set {n}={v}" for n, v in changed.items())
    head = (
        f"# Generated by `python -m uavbench generate {g['family']} --seed {g['seed']}{sets}`\n"
        f"# (generator version {g['version']}). This file is the instance: it runs without\n"
        "# the generator, which only wrote it.\n"
    )
    body = yaml.safe_dump(raw, sort_keys=False, default_flow_style=None, width=92)
    return head + body


def knob_table() -> str:
    """The families and knobs as text (``generate --help``)."""
    width = max(map(len, KNOBS)) + 2
    lines = ["families (knob defaults over the table's):"]
    for name, extra in FAMILIES.items():
        sets = ", ".join(f"{k}={v}" for k, v in extra.items()) or "no dynamics"
        lines.append(f"  {name:<10}{sets}")
    lines += ["", "knobs (default; range):"]
    for k in KNOBS.values():
        lines.append(f"  {k.name:<{width}}{k.doc} ({k.default}; {k.range_text()})")
    return "\n".join(lines)


# --------------------------------------------------------------------------- steps


def _pt(xy) -> list[float]:
    return [round(float(xy[0]), 1), round(float(xy[1]), 1)]


def _hotspots(k: dict, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Hotspot centres (H, 2), m, and user counts (H,), step 1."""
    n, side, spread = k["hotspots"], k["area_m"], k["spread_m"]
    gap = 2.5 * spread
    centers: list[np.ndarray] = []
    for _ in range(2000):
        if len(centers) == n:
            break
        c = rng.uniform(0.15 * side, 0.85 * side, size=2)
        if all(np.hypot(*(c - o)) >= gap for o in centers):
            centers.append(c)
    if len(centers) < n:
        raise GeneratorError(
            f"cannot place {n} hotspots {gap:g} m apart (2.5 spreads) in the inner 70 % of a "
            f"{side:g} m area; fewer hotspots, a smaller spread_m or a larger area_m"
        )
    concentration = 50.0 * (1.0 - k["uneven"]) + 0.6
    shares = rng.dirichlet(np.full(n, concentration))
    counts = np.floor(shares * k["users"]).astype(int)
    counts[np.argsort(-shares)[: k["users"] - counts.sum()]] += 1
    if (counts < 1).any():
        raise GeneratorError(
            f"uneven = {k['uneven']:g} leaves a hotspot without users at users = {k['users']}"
        )
    return np.round(np.array(centers), 1), counts


def _place_discs(count, radius, place, centers, k, params, rng, what) -> list:
    """``count`` discs of ``radius`` placed as ``place`` says (step 2), each keep-out
    clear of the launch point by :data:`LAUNCH_CLEARANCE_M`; [(centre, radius), ...]."""
    side, spread = k["area_m"], k["spread_m"]
    keep_out = radius + params.d_safe_m
    out: list = []
    for _ in range(5000):
        if len(out) == count:
            break
        if place == "over":
            c = centers[rng.integers(len(centers))] + rng.normal(0.0, 0.25 * spread, 2)
        elif place == "between" and len(centers) >= 2:
            i, j = rng.choice(len(centers), size=2, replace=False)
            c = centers[i] + rng.uniform(0.35, 0.65) * (centers[j] - centers[i])
        else:
            c = rng.uniform(0.0, side, size=2)
        if not (0.0 <= c[0] <= side and 0.0 <= c[1] <= side):
            continue
        if np.hypot(*c) < keep_out + LAUNCH_CLEARANCE_M:
            continue
        if place == "away" and (np.hypot(*(centers - c).T) < radius + 2.0 * spread).any():
            continue
        out.append((_pt(c), round(float(radius), 1)))
    if len(out) < count:
        raise GeneratorError(
            f"cannot place {count} {what} of radius {radius:g} m {place!r} in a {side:g} m "
            f"area with every keep-out clear of the launch point (0, 0)"
            + ("; 'away' needs room beyond two spreads of every hotspot" if place == "away" else "")
        )
    return out


def _rate_target(k: dict, counts: np.ndarray, params: SystemParams) -> float:
    """R_min, bit/s (step 3), to 3 significant digits."""
    gain = channel_gain(2.0 * k["spread_m"], params)
    edge = rate_bps(gain, params.p_max_w / counts, params.bandwidth_hz / counts, params)
    r_min = float(k["rate_tightness"] * np.min(edge))
    r_min = float(f"{r_min:.3g}")
    if r_min > best_rate_bps(params) or r_min < 1.0:
        raise GeneratorError(f"rate_tightness = {k['rate_tightness']:g} gives R_min {r_min:g}")
    return r_min


def _fleet(raw: dict, k: dict) -> int:
    """Algorithm 2's minimum fleet plus ``fleet`` (step 4)."""
    try:
        m = deploy(build_scenario(raw), seed=0).n_uavs
    except DeploymentError:
        raise GeneratorError(
            f"rate_tightness = {k['rate_tightness']:g}: Algorithm 2 finds no fleet of at most "
            f"{MAX_UAVS} UAVs that serves every user at R_min = "
            f"{raw['system']['r_min_bps']:g} bit/s; a lower rate_tightness or fewer users"
        ) from None
    fleet = m + k["fleet"]
    if not 1 <= fleet <= MAX_UAVS:
        raise GeneratorError(
            f"fleet = {k['fleet']:+d} on Algorithm 2's M = {m} gives {fleet} UAVs; "
            f"it must be 1 to {MAX_UAVS}"
        )
    if fleet < m:
        _check_servable({**raw, "uavs": {**raw["uavs"], "count": fleet}}, k)
    return fleet


def _check_servable(raw: dict, k: dict) -> None:
    """A fleet below Algorithm 2's: refused when the certified bound (coarse, one slot
    group) proves that no plan of it meets R_min for every user (a bound of -inf)."""
    sc = build_scenario(raw)
    coarse = BoundSettings(slot_group=k["slots"], power_points=2, max_boxes=50)
    if ee_upper_bounds(sc, deploy(sc, seed=0), coarse)["static"].value == -math.inf:
        raise GeneratorError(
            f"fleet = {k['fleet']:+d}: no plan of {raw['uavs']['count']} UAVs serves every user "
            f"at R_min = {raw['system']['r_min_bps']:g} bit/s (the certified bound proves it); "
            "a larger fleet or a lower rate_tightness"
        )


def _dynamics(k: dict, centers, threats, params: SystemParams, rng) -> dict:
    """The ``disturbances:`` block of the knobs (step 5; SPEC 10)."""
    out: dict = {}
    if k["user_speed_mps"] > 0:
        out["mobility"] = {"speed_mps": k["user_speed_mps"], "memory": 0.8}
    if k["off_fraction"] > 0:
        out["activity"] = {"off_fraction": k["off_fraction"], "mean_off_slots": 10}
    if k["wind_mps"] > 0:
        angle = rng.uniform(0.0, 2.0 * math.pi)
        mean = k["wind_mps"] * np.array([math.cos(angle), math.sin(angle)])
        out["wind"] = {"mean_mps": _pt(mean), "gust_sigma_mps": round(k["wind_mps"] / 4, 2)}
    if k["popup"] != "none":
        (center, radius), *_ = _place_discs(
            1, k["popup_radius_m"], k["popup"], centers, k, params, rng, "pop-up threats"
        )
        slot = int(rng.integers(max(2, k["slots"] // 4), max(3, k["slots"] // 2) + 1))
        out["popup_threat"] = {"center": center, "radius_m": radius, "slot": slot}
    return out


def _dynamics_v2(k: dict, centers, counts, params: SystemParams, rng) -> dict:
    """The SPEC 11 part of the ``disturbances:`` block (generator version 2), drawn after
    version 1's so that its draws are unchanged."""
    out: dict = {}
    if k["spread_threat"] != "none":
        (center, radius), *_ = _place_discs(
            1,
            k["spread_radius_m"],
            k["spread_threat"],
            centers,
            k,
            params,
            rng,
            "spreading threats",
        )
        angle = rng.uniform(0.0, 2.0 * math.pi)
        velocity = k["spread_speed_mps"] * np.array([math.cos(angle), math.sin(angle)])
        out["moving_threat"] = {
            "center": center,
            "radius_m": radius,
            "slot": 1,
            "velocity_mps": _pt(velocity),
            "growth_mps": k["spread_growth_mps"],
        }
    if k["drift_hotspots"]:
        side = k["area_m"]
        largest = np.argsort(-counts, kind="stable")[: k["drift_hotspots"]]
        out["drift"] = [
            {
                "hotspot": int(h),
                "route": [_pt(rng.uniform(0.05 * side, 0.95 * side, size=2))],
                "speed_mps": k["drift_speed_mps"],
            }
            for h in largest
        ]
    if k["burst"] != "none":
        t = k["slots"]
        slot = int(rng.integers(max(2, t // 3), max(3, t // 2) + 1))
        out["bursts"] = [
            {
                "slot": slot,
                "hotspot": int(np.argmax(counts)),
                "share": k["burst_share"],
                "arrive": k["burst"] == "arrive",
            }
        ]
    return out


def _dynamics_v3(k: dict, raw: dict) -> dict:
    """The version-3 part of the ``disturbances:`` block (SPEC 11 failure and sensing,
    step 5); it draws nothing, so every earlier draw is unchanged."""
    out: dict = {}
    if k["fail_slot_frac"] > 0:
        t = k["slots"]
        sizes = deploy(build_scenario(raw), seed=0).cluster_sizes
        slot = min(t, max(2, math.ceil(round(k["fail_slot_frac"] * t, 9))))  # 0.3 x 10 is 3
        out["failure"] = {"uav": int(np.argmax(sizes)), "slot": slot}
    if k["sensing_radius_m"] > 0:
        out["sensing"] = {"radius_m": k["sensing_radius_m"]}
    return out


def _check_loads(raw: dict) -> None:
    """The strict loader accepts what the generator writes (else a bug, said as such)."""
    try:
        build_scenario(yaml.safe_load(yaml.safe_dump(raw)))
    except ScenarioError as exc:
        raise GeneratorError(f"the knobs give a scenario the loader refuses: {exc}") from None
