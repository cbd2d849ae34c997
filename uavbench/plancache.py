"""Offline solves made once per store and reused: the plan cache.

A method's open-loop solve is a function of the method, its resolved settings, the
scenario's content, the deployment it starts from and the seed; nothing else
enters ``MethodSpec.solve``. Several jobs of a profile ask for the very same
solve:

* the closed-loop track's ``replay`` and ``track`` controllers fly the plan solved
  on the *undisturbed* scenario (what an offline planner knows), the same plan for
  every disturbance level of a sweep (the ``paper`` profile's robustness
  experiment has 13 levels);
* the open-loop benchmark solves that same undisturbed problem.

:func:`solve_once` stores the first such solve under ``<work_dir>/plans/`` (the
runner's ``<store>/policies/plans``) and hands the stored solution to every later
job with the same key, in any process. Decisions written down here:

* **Key.** sha256 of the canonical JSON of the method name, its settings
  (``as_dict``), the scenario's content hash (``Scenario.hash``: users, threats,
  parameters, disturbances), the deployment's arrays and rule, and the seed; the seed
  is None for a method whose plan does not depend on it at these settings
  (``MethodSpec.plan_seeded``: the NLP with one start, the SCA), so every seed of an
  experiment flies one solve and reports its times. A problem with a ``warm_start``
  plan (the receding-horizon re-solves) is never cached.
* **Timing stays the solve's.** A loaded solution carries the wall time, offline and
  online time, stats, curves and operation counts of the solve that made it, so the
  report's offline/online columns show what the method costs, not how fast a file
  loads. ``stats["plan_cache"]`` says ``"solved"`` or ``"loaded"``; the record's own
  ``wall_s`` (the report's summed job wall time) is what the job really took.
* **Integrity.** The sidecar JSON (written last, so it commits the entry) holds the
  plan file's sha256 and the key's fields; an entry whose plan is missing, changed or
  made for another scenario, or whose JSON does not parse, is solved again and
  overwritten, never trusted. Concurrent workers that miss the same key both solve
  and write the same bytes atomically (solves are deterministic per key).
* **Code versions.** Like the store's finished records (which ``run-all`` skips by
  job hash), an entry is reused by later code; start a fresh store, or delete
  ``plans/``, after changing what a method computes.
"""

from __future__ import annotations

import hashlib
import json
import re
import time
from pathlib import Path

import numpy as np

from .atomic import atomic_write_text
from .jsonable import file_sha256, to_jsonable
from .plan import Plan, PlanError, identity_mismatch, plan_identity, read_plan_identity
from .problems import Solution
from .settings import as_dict

PLANS = "plans"
"""Sub-folder of a problem's ``work_dir`` that holds the cache."""
CACHE_VERSION = 1


def cache_key(spec, problem, settings, seed: int) -> dict:
    """The fields that decide a solve (see the module doc); JSON-ready."""
    dep = problem.deployment
    arrays = (dep.centroids, dep.assignment, dep.start, dep.launch)
    h = hashlib.sha256()
    for arr in arrays:
        h.update(np.ascontiguousarray(arr).tobytes())
    key = {
        "version": CACHE_VERSION,
        "method": spec.name,
        "settings": to_jsonable(as_dict(settings)),
        "scenario": problem.scenario.name,
        "scenario_hash": problem.scenario.hash,
        "deployment": {
            "n_uavs": dep.n_uavs,
            "clustering": dep.clustering,
            "fleet_rule": dep.fleet_rule,
            "arrays_sha256": h.hexdigest(),
        },
        "seed": int(seed) if spec.plan_depends_on_seed(settings) else None,
    }
    device = getattr(settings, "torch_device", None)  # a learner's plan: another device
    if device is not None and device.type != "cpu":  # gives other weights ("auto" resolved;
        key["device"] = device.type  # CPU keys unchanged, as in learners/train.py)
    return key


def entry_paths(work_dir: Path, key: dict) -> tuple[Path, Path]:
    """(plan .npz, sidecar .json) of the entry for ``key``."""
    digest = hashlib.sha256(json.dumps(key, sort_keys=True, default=str).encode()).hexdigest()
    seed = "any" if key["seed"] is None else key["seed"]
    readable = f"{key['method']}-{key['scenario']}-m{key['deployment']['n_uavs']}-s{seed}"
    stem = f"{re.sub(r'[^A-Za-z0-9._-]', '_', readable)}-{digest[:16]}"  # a name, not a path
    folder = Path(work_dir) / PLANS
    return folder / f"{stem}.npz", folder / f"{stem}.json"


def solve_once(spec, problem, settings, seed: int):
    """``spec.solve(problem, settings, seed)`` through the cache; returns
    ``(solution, solve_wall_s)``. Without a ``work_dir``, or with a ``warm_start``, it
    simply solves."""
    cacheable = problem.work_dir is not None and problem.warm_start is None
    key = cache_key(spec, problem, settings, seed) if cacheable else None
    if key is not None:
        hit = _load(problem, key)
        if hit is not None:
            return hit
    t0, cpu0 = time.perf_counter(), time.process_time()
    solution: Solution = spec.solve(problem, settings, seed)
    wall_s = time.perf_counter() - t0
    solution.stats = {**solution.stats, "solve_cpu_s": time.process_time() - cpu0}
    if key is not None:
        _store(problem, key, solution, wall_s)
        solution.stats = {**solution.stats, "plan_cache": "solved"}
    return solution, wall_s


def _store(problem, key: dict, solution, wall_s: float) -> None:
    plan_path, meta_path = entry_paths(problem.work_dir, key)
    plan_path.parent.mkdir(parents=True, exist_ok=True)
    solution.plan.save(plan_path, plan_identity(problem.scenario, solution.plan))
    meta = {
        "key": key,
        "plan_sha256": file_sha256(plan_path),
        "solve_wall_s": wall_s,
        "offline_s": solution.offline_s,
        "online_s": solution.online_s,
        "stats": solution.stats,
        "curves": solution.curves,
        "op_counts": solution.op_counts,
    }
    atomic_write_text(meta_path, json.dumps(to_jsonable(meta), sort_keys=True))


def _load(problem, key: dict):
    """The stored ``(solution, solve_wall_s)`` for ``key``, or None when there is none or
    it cannot be trusted (the module doc's integrity rules)."""
    plan_path, meta_path = entry_paths(problem.work_dir, key)
    try:
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
        if meta.get("key") != json.loads(json.dumps(key, default=str)):
            return None
        if file_sha256(plan_path) != meta.get("plan_sha256"):
            return None
        plan = Plan.load(plan_path)
        if identity_mismatch(read_plan_identity(plan_path), problem.scenario, plan):
            return None
        solution = Solution(
            plan=plan,
            stats={**meta["stats"], "plan_cache": "loaded"},
            curves=meta["curves"],
            offline_s=float(meta["offline_s"]),
            online_s=None if meta["online_s"] is None else float(meta["online_s"]),
            op_counts=meta["op_counts"],
        )
        return solution, float(meta["solve_wall_s"])
    except (OSError, ValueError, KeyError, TypeError, PlanError):
        return None
