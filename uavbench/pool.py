"""A pool of generated instances and the profile that runs it (docs/hard.md).

``write_pool(folder, size, seed)`` draws ``size`` knob settings (:func:`design`) from
:data:`POOL_RANGES`, small enough that the whole pool runs in about an hour on two cores,
writes each instance with :mod:`uavbench.generator` under ``folder/instances/`` and a
profile ``folder/profile.yaml``: the static instances with certified bounds (coarser
settings, :data:`POOL_BOUNDS`, still certified) and loiter, GPSO and SCA; the dynamic
ones in closed loop with the loiter plan replayed and the GPSO and SCA controllers, those
whose world is one for every seed with a realised-world bound (SPEC 11,
:data:`REALISED_BOUNDS`), those whose world depends on the seed (:data:`SEEDED_EXPERIMENT`)
with one such bound per world seed. Run it with ``python -m uavbench run-all --profile
folder/profile.yaml`` from the folder the pool was written from (the profile names the
instances by those relative paths); the report tiers the instances (:mod:`uavbench.report.pool`).

The design is stratified: instance i takes family ``FAMILY_CYCLE[i % len]`` and each
numeric knob a uniform draw in its pool range, from ``SeedSequence([seed, i, POOL_STREAM])``,
so the first n instances of a larger pool are the pool of n.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .atomic import atomic_write_text
from .generator import KNOBS, GeneratorError, generate, instance_text
from .sim import SEEDED_DISTURBANCES

POOL_STREAM = 0x9001
POOL_RANGES: dict[str, tuple] = {
    "users": (60, 240),
    "hotspots": (2, 5),
    "spread_m": (100.0, 400.0),
    "uneven": (0.0, 1.0),
    "area_m": (2000.0, 5000.0),
    "altitude_m": (100.0, 400.0),
    "threats": (0, 4),
    "threat_radius_m": (150.0, 700.0),
    "threat_place": ("over", "between", "away", "random"),
    "rate_tightness": (0.2, 0.7),
    "fleet": (-1, 1),
    "slots": (20, 30),
}
"""The pool's range of each knob it varies (inside the knob's own range; integers
inclusive; a tuple of names is a choice)."""
FAMILY_CYCLE = ("static", "static", "static", "static", "walking", "popup", "windy", "storm")
"""Families in turn: four static instances in eight, then one of each dynamic family."""
POOL_BOUNDS = {"slot_group": 30, "power_points": 4, "max_boxes": 400}
"""Bound settings of the pool: one slot group, fewer power points and boxes (coarser,
still certified; the hard set gets the default, full-precision settings)."""
REALISED_BOUNDS = {"slot_group": 30, "power_points": 4, "max_boxes": 100}
"""Bound settings of the pool's realised-world bounds (SPEC 11): fewer power points and
boxes than the full bound, and groups of up to 30 slots (users that move are boxes within a
group, :mod:`uavbench.realised_bound`); looser, still certified."""
STATIC_EXPERIMENT = "pool-static"
DYNAMIC_EXPERIMENT = "pool-dynamic"
"""The closed-loop instances whose world is one for every seed: they get a realised-world
bound (SPEC 11) at :data:`REALISED_BOUNDS`."""
SEEDED_EXPERIMENT = "pool-seeded"
"""The closed-loop instances whose world depends on the seed (wind, walking users): a
realised-world bound per world seed (SPEC 11) at :data:`REALISED_BOUNDS`."""
LOOP_EXPERIMENTS = (DYNAMIC_EXPERIMENT, SEEDED_EXPERIMENT)
SEEDED_SECTIONS = SEEDED_DISTURBANCES
"""Disturbances that make the world depend on the seed."""
STATIC_METHODS = ["loiter", "gpso", "sca"]
LOOP_METHODS = [
    {"method": "loiter", "label": "loiter-replay", "controller": "replay"},
    {"method": "gpso", "label": "gpso-replan", "controller": "replan"},
    {"method": "sca", "label": "sca-mpc", "controller": "replan"},
]


def world_kind(disturbances: dict | None) -> str:
    """How an instance runs, from its ``disturbances:`` mapping: ``static`` (none: open
    loop, a static bound), ``seeded`` (its world depends on the seed: closed loop, no bound
    yet) or ``dynamic`` (closed loop, a realised-world bound)."""
    if not disturbances:
        return "static"
    return "seeded" if set(disturbances) & set(SEEDED_SECTIONS) else "dynamic"


def design(
    size: int, seed: int = 0, families: tuple[str, ...] = FAMILY_CYCLE
) -> list[tuple[str, int, dict[str, Any]]]:
    """``size`` (family, generator seed, knobs) triples (module doc); ``families`` is the
    cycle of families to draw in turn."""
    out = []
    for i in range(size):
        rng = np.random.default_rng(np.random.SeedSequence([seed, i, POOL_STREAM]))
        knobs: dict[str, Any] = {}
        for name, spec in POOL_RANGES.items():
            if isinstance(spec[0], str):
                knobs[name] = spec[int(rng.integers(len(spec)))]
            elif KNOBS[name].integer:
                knobs[name] = int(rng.integers(spec[0], spec[1] + 1))
            else:
                knobs[name] = round(float(rng.uniform(*spec)), 2)
        if knobs["hotspots"] < 2 and knobs["threat_place"] == "between":
            knobs["threat_place"] = "random"
        out.append((families[i % len(families)], int(rng.integers(2**31)), knobs))
    return out


def write_pool(
    folder: str | Path, size: int, seed: int = 0, log=print, families=FAMILY_CYCLE
) -> dict:
    """Write the pool's instances and profile under ``folder``; a drawn knob setting the
    generator refuses is logged and left out (the pool says how many). Returns counts."""
    folder = Path(folder)
    static, dynamic, seeded, refused = [], [], [], []
    for i, (family, gen_seed, knobs) in enumerate(design(size, seed, tuple(families))):
        try:
            raw = generate(family, gen_seed, knobs)
        except GeneratorError as exc:
            refused.append(f"pool-{i:03d} ({family}): {exc}")
            continue
        name = f"pool-{i:03d}-{family}"
        raw["name"] = name
        path = folder / "instances" / f"{name}.yaml"
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(path, instance_text(raw))
        entry = {"scenario": path.as_posix(), "label": name}
        kind = world_kind(raw.get("disturbances"))
        {"static": static, "dynamic": dynamic, "seeded": seeded}[kind].append(entry)
    for line in refused:
        log(f"refused {line}")
    text = _profile_text(size, seed, static, dynamic, seeded, tuple(families))
    atomic_write_text(folder / "profile.yaml", text)
    return {
        "static": len(static),
        "dynamic": len(dynamic) + len(seeded),
        "refused": len(refused),
    }


def _profile_text(
    size: int, seed: int, static: list, dynamic: list, seeded: list, families: tuple
) -> str:
    experiments = []
    if static:
        experiments.append(
            {
                "name": STATIC_EXPERIMENT,
                "methods": STATIC_METHODS,
                "scenarios": static,
                "bounds": POOL_BOUNDS,
            }
        )
    if dynamic:
        experiments.append(
            {
                "name": DYNAMIC_EXPERIMENT,
                "closed_loop": True,
                "methods": LOOP_METHODS,
                "scenarios": dynamic,
                "bounds": REALISED_BOUNDS,
            }
        )
    if seeded:
        experiments.append(
            {
                "name": SEEDED_EXPERIMENT,
                "closed_loop": True,
                "methods": LOOP_METHODS,
                "scenarios": seeded,
                "bounds": REALISED_BOUNDS,
            }
        )
    profile = {
        "name": "pool",
        "description": f"{size} generated instances (pool seed {seed}), quick budgets",
        "budget": "quick",
        "seeds": [0],
        "experiments": experiments,
    }
    cycle = "" if families == FAMILY_CYCLE else f" --families {','.join(families)}"
    head = f"# Written by `python -m uavbench pool --size {size} --seed {seed}{cycle}`.\n"
    return head + yaml.safe_dump(profile, sort_keys=False, default_flow_style=None, width=100)
