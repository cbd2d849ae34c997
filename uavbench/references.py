"""Per-problem reference values the report compares every method with (issue: scoring
rigour): the certified EE upper bounds of :mod:`uavbench.bounds` and the power sweep
(EE and coverage of the loiter plan with every transmit power scaled by a factor).

They depend on the problem only (users, system parameters, threats and the TAKM start),
so the runner computes each once, as a task beside the jobs, and caches it in the store
under ``bounds/<key>.json``. The key hashes exactly what the bound reads, so ``paper``
and ``paper-accel`` share one file: the bounds ignore the acceleration limit (adding a
constraint only removes plans, so a bound without it is still a bound) and the reward
weights (EE does not depend on them).

A world that depends on the seed (wind, walking users, random activity; SPEC 10-11) has
one realised-world bound per world seed, keyed by ``bound_key(..., world_seed)``. A
closed-loop job flies the world of its own seed (:func:`uavbench.store.world_seed_of`),
so its run is compared with that world's bound (:func:`uavbench.store.references_of`);
every other problem keeps its one bound and key.
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import asdict
from importlib import resources

import numpy as np

from .bounds import BOUND_VERSION, BoundSettings, ee_upper_bounds
from .evaluator import evaluate_batch
from .realised_bound import key_part, realised_bounds
from .sim import make_world, seeded_disturbances
from .trajectories import loiter_plan

POWER_FRACTIONS = (0.125, 0.25, 0.5, 0.7, 0.8, 0.9, 0.95, 1.0)
"""Transmit power as a fraction of P_max in the power sweep."""
IGNORED_PARAMS = ("a_max_mps2", "e_max_bit_per_j", "zeta_e", "zeta_c", "zeta_saf")
"""System parameters neither bound nor sweep reads (dynamics and reward only)."""


def bound_key(scenario, deployment, settings: BoundSettings, world_seed: int | None = None) -> str:
    """sha256 (16 hex) of what the references read: users, threats, the relevant system
    parameters, the start positions, the bound settings and ``BOUND_VERSION``; for a
    world that changes (SPEC 10-11, a realised-world bound) also the disturbances."""
    params = {k: v for k, v in asdict(scenario.params).items() if k not in IGNORED_PARAMS}
    h = hashlib.sha256()
    h.update(f"bounds-v{BOUND_VERSION}".encode())
    h.update(json.dumps(params, sort_keys=True, default=str).encode())
    h.update(json.dumps(asdict(settings), sort_keys=True).encode())
    for arr in (
        scenario.users,
        scenario.threat_centers_m,
        scenario.keep_out_radii_m,
        deployment.start,
    ):
        h.update(np.ascontiguousarray(arr, dtype=np.float64).tobytes())
    if not scenario.disturbances.world_is_static:  # static worlds keep their keys
        h.update(json.dumps(asdict(scenario.disturbances), sort_keys=True, default=str).encode())
        h.update(key_part(scenario).encode())  # "" unless the users move: those keys stay
    if world_seed is not None:
        h.update(f"world-seed-{int(world_seed)}".encode())
    return h.hexdigest()[:16]


def facts_bound_version(scenario) -> int | str:
    """The ``bound_version`` a problem's scenario facts record beside its bound keys:
    ``BOUND_VERSION``, with :func:`~uavbench.realised_bound.key_part` for a world whose
    users move, so that a change of that relaxation alone makes the runner key its bound
    again (:func:`bound_key` changes with it)."""
    part = key_part(scenario)
    return f"{BOUND_VERSION}+{part}" if part else BOUND_VERSION


def main_bound(refs: dict) -> dict | None:
    """The bound a problem's runs are compared with: the reachable bound of a static
    world, the realised-world bound of a changing one (None when neither is stored)."""
    b = refs["bounds"]
    return b.get("reachable", b.get("realised"))


def power_sweep(scenario, problem, fractions=POWER_FRACTIONS, world=None) -> dict:
    """EE and coverage of the loiter plan with every power at ``fraction x P_max``: the
    measured dEE/dP behind the OPSO-vs-GPSO finding (docs/model.md); in ``world`` when
    given (a realised world, SPEC 11), else the scenario's."""
    plan, _ = loiter_plan(problem)
    frac = np.asarray(fractions, dtype=np.float64)
    positions = np.broadcast_to(plan.positions, (len(frac), *plan.positions.shape))
    powers = frac[:, None, None] * plan.tx_power_w[None]
    batch = evaluate_batch(scenario, positions, powers, world)
    return {
        "fractions": frac.tolist(),
        "ee": np.asarray(batch.ee, dtype=np.float64).tolist(),
        "coverage": np.asarray(batch.coverage, dtype=np.float64).tolist(),
        "feasible": np.asarray(batch.feasible, dtype=bool).tolist(),
    }


def compute_references(
    scenario,
    problem,
    settings: BoundSettings | None = None,
    n_workers: int = 1,
    progress=None,
    world_seed: int | None = None,
) -> dict:
    """The bounds and the power sweep of one problem, JSON-ready (``n_workers`` and
    ``progress`` as in :func:`~uavbench.bounds.ee_upper_bounds`): the three kinds of a
    static world; of a changing one, the single-user and the realised-world bound of
    :func:`realised_world` (``world_seed``: of that seed's world)."""
    st = settings or BoundSettings()
    t0 = time.perf_counter()
    world = None
    if scenario.disturbances.world_is_static:
        found = ee_upper_bounds(scenario, problem.deployment, st, progress, n_workers)
    else:
        world = realised_world(scenario, problem, world_seed)
        found = realised_bounds(scenario, problem.deployment, world, st, progress, n_workers)
    refs = {
        "key": bound_key(scenario, problem.deployment, st, world_seed),
        "scenario_hash": scenario.hash,
        "bounds": {kind: b.to_dict() for kind, b in found.items()},
        "power_sweep": power_sweep(scenario, problem, world=world),
        "wall_s": time.perf_counter() - t0,
    }
    if world_seed is not None:  # one world of a world that depends on the seed
        refs["world_seed"] = int(world_seed)
    return refs


def realised_world(scenario, problem, world_seed: int | None = None):
    """The world the realised-world bound is computed on (SPEC 11): the one world every
    run of the scenario flies, or the world of ``world_seed``. A world that depends on
    the seed (wind, walking users, random activity) needs the seed, one line."""
    seeded = seeded_disturbances(scenario)
    if world_seed is not None:
        return make_world(scenario, problem.n_uavs, int(world_seed))
    if seeded:
        raise ValueError(
            f"{scenario.name}: its world depends on the seed ({', '.join(seeded)}); the "
            "realised-world bound of one world is `python -m uavbench bound NAME --world-seed S`"
        )
    return make_world(scenario, problem.n_uavs, 0)


SHIPPED_DIR = "data/bounds"
"""Where the package keeps the references of its shipped scenarios (under ``uavbench/``),
one ``<key>.json`` per problem, written by ``scripts/ship_bounds.py``."""


def shipped_references() -> dict[str, dict]:
    """The references that ship with the package, by :func:`bound_key`: a run-all copies
    the one a problem needs into its store instead of computing it (the key hashes every
    input of the bound and ``BOUND_VERSION``, so a shipped file is only ever found for the
    exact problem it was computed on). Empty when none ship."""
    folder = resources.files("uavbench").joinpath(SHIPPED_DIR)
    if not folder.is_dir():
        return {}
    out = {}
    for entry in sorted(folder.iterdir(), key=lambda e: e.name):
        if entry.name.endswith(".json"):
            refs = json.loads(entry.read_text())
            out[refs["key"]] = refs
    return out
