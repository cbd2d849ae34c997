"""One job and the run loop: :func:`run_job` runs a :class:`~uavbench.jobs.Job` and writes
its record; :func:`run_jobs` runs a profile's jobs not yet finished
(:mod:`uavbench.freshness`) on a process pool or on Ray, with the certified bounds of
their problems beside them.

Each job runs in its own worker process and writes its own record (see
:mod:`uavbench.store`); a failing job is recorded as failed and the rest go
on. Records from the local pool and from Ray are identical up to wall times. Profiles,
jobs and their validation are :mod:`uavbench.jobs` (re-exported here).
"""

from __future__ import annotations

import hashlib
import importlib
import os
import re
import time
import traceback
import warnings
from dataclasses import asdict, dataclass, field
from functools import partial
from pathlib import Path

import numpy as np

from . import bounds, store
from .bounds import BoundSettings, live_min_tx_power_w
from .closedloop import run_closed_loop
from .console import result_words
from .costs import progress_rows, progress_text, shared_work_group  # noqa: F401 (dry run)
from .deploy import DEPLOY_SEED, DeploymentError, deploy
from .executors import TaskHooks, require_ray, run_local, run_ray
from .fields import ProfileError
from .freshness import current_scenario_hash, finished_or_why
from .jobs import Job, load_spec, resolved_controller, scenario_spec, seed_rounds
from .methods import make_problem
from .plan import plan_identity
from .references import (
    bound_key,
    compute_references,
    facts_bound_version,
    main_bound,
    shipped_references,
)
from .scenario import ScenarioError
from .sim import make_world, seeded_disturbances

_methods = importlib.import_module("uavbench.methods")
"""The module :mod:`uavbench.methods` (the package's attribute of that name is the registry's
``methods()``): :func:`_run_into` looks ``run_method`` up on it at call time, so a wrapped
one is seen."""

# --------------------------------------------------------------------------- one job


def run_job(job: Job, root: str | Path) -> dict:
    """Run one job and write its :class:`~uavbench.store.Record`; never raises for a failing
    method. The warnings it raises are caught, not printed, and kept in the record
    (:func:`warning_entries`). Returns the one-line summary of :func:`summary_line`."""
    root = Path(root)
    job_dir = root / "runs" / job.dirname
    job_dir.mkdir(parents=True, exist_ok=True)
    os.utime(job_dir)  # marks the start (the runner tells a running job from a queued one)
    record = store.Record(
        job=asdict(job), key=job.key, config_hash=job.config_hash, status="failed"
    )
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")  # every one, kept in the record (not printed),
        for quiet in QUIET_WARNINGS:  # less those Python hides by default
            warnings.simplefilter("ignore", quiet)
        _run_into(record, job, root, job_dir)
    record.warnings = warning_entries(caught)
    record.wall_s = time.perf_counter() - t0
    if record.provenance:
        store.note_moved_checkout(record.provenance)  # a change during the job counts too
    store.write_record(job_dir, record)
    return _summary(record)


QUIET_WARNINGS = (DeprecationWarning, PendingDeprecationWarning, ImportWarning, ResourceWarning)
"""Warning categories a job's record leaves out (Python's default filters hide them too)."""


def warning_entries(caught: list) -> list[dict]:
    """Caught warnings, once each in order of first appearance, with their count:
    {category, message, where (file name:line), count}."""
    entries: dict[tuple, dict] = {}
    for w in caught:
        where = f"{Path(w.filename).name}:{w.lineno}"
        key = (w.category.__name__, str(w.message), where)
        if key in entries:
            entries[key]["count"] += 1
        else:
            entries[key] = {"category": key[0], "message": key[1], "where": where, "count": 1}
    return list(entries.values())


def warning_lines(key: str, entries: list[dict]) -> list[str]:
    """The console lines of a job's caught warnings, one per distinct warning."""
    return [
        f"warning {key}: {w['where']} {w['category']}: {w['message']}"
        + (f" (x{w['count']})" if w["count"] > 1 else "")
        for w in entries
    ]


def _run_into(record: store.Record, job: Job, root: Path, job_dir: Path) -> None:
    """Run the job and fill ``record`` (ok with its sealed plan, or failed with the error)."""
    try:
        scenario = job.load_scenario()
        record.provenance = store.provenance(scenario)
        run = _methods.run_method
        if job.controller is not None:
            run = _closed_loop(resolved_controller(job))
        result = run(
            job.method,
            scenario,
            seed=job.seed,
            budget=job.budget,
            config=dict(job.config),
            n_uavs=job.n_uavs,
            work_dir=root / "policies",
        )
        if result.plan.n_slots != scenario.params.n_slots:
            raise ValueError(
                f"plan has {result.plan.n_slots} slots, scenario "
                f"{scenario.name!r} has {scenario.params.n_slots}"
            )
        _check_world_seed(job, result.plan)
        identity = plan_identity(scenario, result.plan)
        store.save_plan(job_dir / store.PLAN, result.plan, identity)
        (job_dir / store.CURVES).unlink(missing_ok=True)  # a stale one from an earlier try
        if result.curves:
            store.write_curves(job_dir / store.CURVES, result.curves)
        _fill_ok(record, result, scenario)
        store.seal(record, job_dir, identity)
    except Exception as exc:  # a failing job is recorded, the others go on
        record.error = f"{type(exc).__name__}: {exc}"
        record.traceback = traceback.format_exc(limit=20)


def _check_world_seed(job: Job, plan) -> None:
    """A ValueError when a closed-loop run flew another world than its job's seed draws:
    the realised-world bound of that seed (:func:`record_scenarios`) would not be its."""
    flew, own = plan.world_seed, store.world_seed_of(asdict(job))
    if own is not None and flew is not None and flew != own:
        raise ValueError(f"the run flew the world of seed {flew}, its job has seed {job.seed}")


def _closed_loop(controller: str):
    def run(*args, **kwargs):
        return run_closed_loop(*args, controller=controller, **kwargs)

    return run


def _fill_ok(record: store.Record, result, scenario) -> None:
    """The evaluator's metrics and the problem's facts of a finished run."""
    m = result.metrics
    record.status = "ok"
    record.metrics = m.summary()
    record.per_slot = {
        "ee": m.ee_per_slot,
        "coverage": m.coverage_per_slot,
        "total_power_w": m.total_power_w,
        "reward": m.reward_per_slot,
    }
    record.final_rates_bps = m.rates_bps[-1]
    record.users_per_uav_final = m.users_per_uav[-1]
    record.deployment = result.deployment.to_dict(scenario)
    record.dims = asdict(result.dims)
    record.r_min_bps = scenario.params.r_min_bps
    record.plan_facts = {
        "start_m": result.plan.positions[0],
        "min_tx_power_w": live_min_tx_power_w(result.plan.tx_power_w, _alive(scenario, result)),
    }
    record.stats = result.stats


def _alive(scenario, result):
    """(T, M) alive UAVs of a world with a failure (the same for every seed), else None."""
    if scenario.disturbances.failure is None:
        return None
    return make_world(scenario, result.plan.tx_power_w.shape[1], 0).alive_uavs


SUMMARY_METRICS = (
    "ee",
    "coverage",
    "feasible",
    "valid",
    "safety_violation_pct",
    "safety_violation_slots",
    "rate_violations",
    "dynamics_violations",
)
"""The metrics a job's console line reads (:func:`uavbench.console.result_words`)."""


def _summary(record: store.Record) -> dict:
    out = {"key": record.key, "status": record.status, "wall_s": record.wall_s}
    if record.ok:
        out["metrics"] = {k: record.metrics.get(k) for k in SUMMARY_METRICS}
    else:
        out["error"] = record.error
    out["warnings"] = warning_lines(record.key, record.warnings or [])
    return out


def summary_line(s: dict) -> str:
    """One line per finished job or bound task: EE in Mbit/J, feasible or infeasible (SPEC
    10, with what makes it infeasible), coverage and unsafe slots that never round a share
    below 1 to 100 % (:mod:`uavbench.console`), and the solver warnings the job caught."""
    if s["status"] == "ok" and "bound" in s:
        bound = s["bound"] / 1e6
        source = "shipped" if s.get("shipped") else f"{s['wall_s']:.1f} s"
        return f"done   {s['key']}: EE upper bound {bound:.4f} Mbit/J ({source})"
    if s["status"] == "ok":
        n_warn = len(s.get("warnings") or [])
        warned = f", {n_warn} kind(s) of warning" if n_warn else ""
        return f"done   {s['key']}: {result_words(s['metrics'])} ({s['wall_s']:.1f} s{warned})"
    return f"FAILED {s['key']}: {s['error']}"


# --------------------------------------------------------------------------- tasks


def _task_name(task) -> str:
    return task.name if isinstance(task, BoundTask) else task.dirname


def _was_running(task, root: Path, started: float) -> bool:
    """Whether a task had started in the pool that broke: a job touches its folder when it
    starts (:func:`run_job`); a bound task leaves no trace, so it counts as running."""
    if isinstance(task, BoundTask):
        return True
    job_dir = root / "runs" / task.dirname
    return job_dir.is_dir() and job_dir.stat().st_mtime >= started - 1.0


def _finished_summary(job, root: Path) -> dict | None:
    """The summary of a job whose ok record was written and verifies (its worker died
    after writing it, or reporting it failed): never overwrite a finished result."""
    if isinstance(job, BoundTask) or finished_or_why(root / "runs" / job.dirname, job):
        return None
    return _summary(store.read_record(root / "runs" / job.dirname))


def _record_crash(job, root: Path, exc: BaseException) -> dict:
    if isinstance(job, BoundTask):
        return {"key": job.name, "status": "failed", "error": f"worker crashed: {exc}"}
    record = store.Record(
        job=asdict(job),
        key=job.key,
        config_hash=job.config_hash,
        status="failed",
        error=f"worker crashed: {type(exc).__name__}: {exc}",
    )
    store.write_record(root / "runs" / job.dirname, record)
    return _summary(record)


@dataclass(frozen=True)
class BoundTask:
    """Compute one problem's references (certified bounds, power sweep) into the store, or
    of one world seed's world where the problem's world depends on the seed."""

    spec: dict
    """The problem, as :func:`scenario_spec` gives it."""
    label: str
    """The scenario label of the first job that asked for it (for messages)."""
    key: str
    """:func:`uavbench.references.bound_key` of the problem: its file name in the store."""
    settings: dict = field(default_factory=dict)
    """The :class:`~uavbench.bounds.BoundSettings` fields the experiment set (none: the
    defaults)."""
    world_seed: int | None = None
    """The world seed whose realised world is bounded (SPEC 11; a world that depends on
    the seed, :func:`~uavbench.store.world_seed_of` of its jobs); None: the problem's
    one world."""

    @property
    def name(self) -> str:
        """Readable identity (with the world seed where there is one)."""
        seed = "" if self.world_seed is None else f"/world-seed-{self.world_seed}"
        return f"bounds/{self.label}{seed}"


@dataclass(frozen=True)
class WantedBounds:
    """What the bound experiments of a run ask for (:func:`wanted_bounds`): ``settings``,
    problem key -> the bound settings; ``world_seeds``, problem key -> the sorted world
    seeds its jobs fly, for a world that depends on the seed (one bound per seed)."""

    settings: dict[str, dict]
    world_seeds: dict[str, list[int]]


def record_scenarios(
    jobs: list[Job],
    root: Path,
    bound_experiments: dict[str, dict] | None = None,
    hashes: dict | None = None,
    use_shipped: bool = True,
    on_shipped=None,
) -> list[BoundTask]:
    """Write each distinct problem's TAKM and CKM deployments (the same M) to the store,
    once, for the report's maps and clustering facts; returns the bound tasks still to
    compute (:func:`wanted_bounds`): one per problem a job of ``bound_experiments``
    (experiment -> bound settings, :func:`~uavbench.jobs.bound_experiments`) runs on
    (problems that share a bound key share the task), and of a problem whose world depends
    on the seed one per world seed its jobs fly (its facts keep ``bound_keys``, world seed
    -> key, instead of ``bound_key``). Facts made by other bound code (``bound_version``)
    are made again, so the bound is recomputed under its new key. A scenario that cannot be
    loaded or deployed is skipped here; its jobs record the error. ``hashes``: the
    scenario-hash cache of :func:`current_scenario_hash`, shared with the caller's checks.
    A bound that ships with the package (:func:`~uavbench.references.shipped_references`,
    same key) is copied into the store instead of computed, unless ``use_shipped`` is
    False; ``on_shipped(bound_key)`` is called for each one copied."""
    existing = {store.problem_key(f["spec"]): f for f in store.read_scenario_facts(root)}
    stored_bounds = set(store.read_references(root))
    shipped = shipped_references() if use_shipped else {}
    hashes = {} if hashes is None else hashes
    wants = wanted_bounds(jobs, bound_experiments or {}, hashes)
    versions: dict[str, int | str | None] = {}
    tasks: dict[str, BoundTask] = {}
    seen = set()
    for job in jobs:
        spec = scenario_spec(job)
        key = store.problem_key(spec)
        if key in seen:
            continue
        seen.add(key)
        facts = existing.get(key)
        now = current_scenario_hash(job, hashes)
        if _facts_to_make(facts, key, wants, now, partial(_bound_version, job, versions)):
            facts = _problem_facts(job, wants.settings.get(key), _seeds_to_key(facts, key, wants))
            if facts is None:
                continue
            label = re.sub(r"[^A-Za-z0-9._-]", "_", job.scenario_label).lstrip(".")[:60]
            name = f"{label or 'scenario'}-{hashlib.sha256(key.encode()).hexdigest()[:8]}"
            store.write_scenario_facts(root, name, facts)
        if key not in wants.settings:
            continue
        for seed, bkey in _wanted_keys(facts, wants.world_seeds.get(key)):
            if bkey in shipped and bkey not in stored_bounds:
                store.write_references(root, {**shipped[bkey], "shipped": True})  # computed once
                stored_bounds.add(bkey)
                if on_shipped is not None:
                    on_shipped(bkey)
            if bkey not in stored_bounds:
                tasks.setdefault(
                    bkey, BoundTask(spec, job.scenario_label, bkey, wants.settings[key], seed)
                )
    return list(tasks.values())


def _bound_version(job: Job, cache: dict) -> int | str | None:
    """:func:`~uavbench.references.facts_bound_version` of the job's scenario (None when it
    does not load); ``cache`` maps problem keys to it."""
    key = store.problem_key(asdict(job))
    if key not in cache:
        try:
            cache[key] = facts_bound_version(job.load_scenario())
        except (ValueError, OSError):
            cache[key] = None
    return cache[key]


def _facts_to_make(
    facts: dict | None, key: str, wants: WantedBounds, now: str | None, version=None
) -> bool:
    """Whether a problem's scenario facts are to be made (again): none yet, the scenario
    edited since, or a bound wanted whose key they lack (another world seed too), made by
    other bound code (``version()``: the bound version the facts should record, None when
    unknown) or under other settings."""
    if facts is None or (now is not None and facts.get("scenario_hash") != now):
        return True
    if key not in wants.settings:
        return False
    seeds = wants.world_seeds.get(key)
    if seeds is None:
        has_keys = "bound_key" in facts
    else:
        has_keys = all(str(s) in facts.get("bound_keys", {}) for s in seeds)
    if not has_keys or facts.get("bound_settings", {}) != wants.settings[key]:
        return True
    expected = None if version is None else version()
    return facts.get("bound_version") != (bounds.BOUND_VERSION if expected is None else expected)


def _seeds_to_key(facts: dict | None, key: str, wants: WantedBounds) -> list[int] | None:
    """The world seeds new facts key bounds for (each key made anew): those wanted now and
    those the old facts keyed (another run's seeds); None for a problem with one bound."""
    seeds = wants.world_seeds.get(key)
    if seeds is None:
        return None
    kept = {int(s) for s in (facts or {}).get("bound_keys", {})}
    return sorted(kept | set(seeds))


def _wanted_keys(facts: dict, seeds: list[int] | None) -> list[tuple[int | None, str]]:
    """(world seed, bound key) of each bound a problem's jobs want: its one bound (seed
    None), or one per world seed its jobs fly."""
    if seeds is None:
        return [(None, facts["bound_key"])]
    return [(s, facts["bound_keys"][str(s)]) for s in seeds]


def wanted_bounds(jobs: list[Job], bound_experiments: dict, hashes=None) -> WantedBounds:
    """The bounds the jobs of ``bound_experiments`` ask for (:class:`WantedBounds`). A
    :class:`ProfileError` (one line) when two experiments ask for one problem's bound with
    different settings, or when a job of a world that depends on the seed flies no world
    seed (open loop). ``hashes``: as in :func:`record_scenarios`."""
    hashes = {} if hashes is None else hashes
    settings: dict[str, dict] = {}
    world_seeds: dict[str, set[int]] = {}
    seeded: dict[str, list[str]] = {}
    for j in jobs:
        if j.experiment not in bound_experiments:
            continue
        key, wanted = store.problem_key(asdict(j)), bound_experiments[j.experiment]
        if settings.setdefault(key, wanted) != wanted:
            raise ProfileError(
                f"experiment {j.experiment} bounds {j.scenario_label} with settings "
                f"{wanted}, another experiment with {settings[key]}: give both the same"
            )
        if key not in seeded:
            seeded[key] = _seeded(j, hashes)
        if not seeded[key]:
            continue
        seed = store.world_seed_of(asdict(j))
        if seed is None:
            raise ProfileError(
                f"{j.key}: experiment {j.experiment} asks for bounds, and the world of "
                f"{j.scenario_label!r} depends on the seed ({', '.join(seeded[key])}), but "
                "an open-loop job flies no world seed: put it in a closed_loop experiment"
            )
        world_seeds.setdefault(key, set()).add(seed)
    return WantedBounds(settings, {k: sorted(v) for k, v in world_seeds.items()})


def _seeded(job: Job, hashes: dict) -> list[str]:
    """The job's seeded disturbances (:func:`~uavbench.sim.seeded_disturbances`; none when
    its scenario does not load: its job records why); fills the scenario-hash cache."""
    try:
        sc = job.load_scenario()
    except (ValueError, OSError):
        return []
    hashes.setdefault(store.problem_key(asdict(job)), sc.hash)
    return seeded_disturbances(sc)


def _problem_facts(
    job: Job, bound_settings: dict | None, world_seeds: list[int] | None = None
) -> dict | None:
    """A job's problem: spec, scenario hash, TAKM and CKM deployments (and, with
    ``bound_settings``, the key of its bound under those settings; with ``world_seeds``,
    ``bound_keys``: the key of each of those worlds' bound)."""
    try:
        sc = job.load_scenario()
        takm = deploy(sc, seed=DEPLOY_SEED, clustering="takm", n_uavs=job.n_uavs)
        ckm = deploy(sc, seed=DEPLOY_SEED, clustering="ckm", n_uavs=takm.n_uavs)
    except (ScenarioError, DeploymentError):
        return None
    facts = {
        "spec": scenario_spec(job),
        "label": job.scenario_label,
        "scenario_hash": sc.hash,
        "takm": takm.to_dict(sc),
        "ckm": ckm.to_dict(sc),
    }
    if bound_settings is not None:
        st = BoundSettings(**bound_settings)
        if world_seeds is None:
            facts["bound_key"] = bound_key(sc, takm, st)
        else:
            facts["bound_keys"] = {str(s): bound_key(sc, takm, st, s) for s in world_seeds}
        facts["bound_version"] = facts_bound_version(sc)
        facts["bound_settings"] = bound_settings
    return facts


def run_bound_task(task: BoundTask, root: str | Path) -> dict:
    """Compute and store one problem's references (of its world seed's world, where it has
    one); never raises. Returns a summary."""
    t0 = time.perf_counter()
    try:
        sc = load_spec(task.spec)
        problem = make_problem(sc, n_uavs=task.spec["n_uavs"])
        settings = BoundSettings(**task.settings)
        refs = compute_references(sc, problem, settings, world_seed=task.world_seed)
        if refs["key"] != task.key:
            raise RuntimeError(f"bound key changed from {task.key} to {refs['key']}")
        store.write_references(Path(root), {**refs, "spec": task.spec, "label": task.label})
        bound = main_bound(refs)["value"]
        return {
            "key": task.name,
            "status": "ok",
            "wall_s": time.perf_counter() - t0,
            "bound": bound,
        }
    except Exception as exc:  # a failing bound is reported, the jobs go on
        err = f"{type(exc).__name__}: {exc}"
        return {
            "key": task.name,
            "status": "failed",
            "error": err,
            "wall_s": time.perf_counter() - t0,
        }


def run_task(task, root: str | Path) -> dict:
    """A pool task: a :class:`Job` or a :class:`BoundTask`."""
    store.code_commit()  # a Ray worker's first task: the code it imports from now on
    if isinstance(task, BoundTask):
        return run_bound_task(task, root)
    return run_job(task, root)


def _task_group(task) -> str | None:
    """A job's :func:`~uavbench.costs.shared_work_group`; a bound task has none."""
    return None if isinstance(task, BoundTask) else shared_work_group(task)


HOOKS = TaskHooks(
    run=run_task,
    name=_task_name,
    started_since=_was_running,
    finished=_finished_summary,
    crashed=_record_crash,
    group=_task_group,
)
"""The runner's answers to the executors' questions about its jobs and bound tasks."""


def run_jobs(
    jobs: list[Job],
    root: str | Path,
    executor: str = "local",
    n_workers: int | None = None,
    address: str | None = None,
    progress: bool = True,
    log=print,
    bound_experiments: dict[str, dict] | None = None,
    wait: bool = False,
    bound_problems: set[str] | None = None,
) -> dict:
    """Run the jobs not yet finished, in :func:`seed_rounds`, and beside them
    (:func:`beside`) the bound tasks (:class:`BoundTask`) of the problems that jobs of
    ``bound_experiments`` run on and whose bound is neither stored nor shipped; returns
    counts {done, failed, skipped, bounds (computed), bounds_shipped (copied from the
    package)}. The store is locked meanwhile (:func:`store.locked`; ``wait`` queues
    behind another run). ``bound_problems``: compute only the bound tasks of these problem
    keys (a shard's, :func:`uavbench.shards.select_shard`); None: every one."""
    if isinstance(n_workers, bool) or (
        n_workers is not None and not (isinstance(n_workers, int) and n_workers >= 1)
    ):
        raise ValueError(f"--jobs must be an integer >= 1, got {n_workers!r}")
    if executor not in ("local", "ray"):
        raise ValueError(f"executor must be 'local' or 'ray', got {executor!r}")
    if executor == "ray":
        require_ray()
    with store.locked(Path(root), wait=wait):
        return _run_jobs(
            jobs,
            Path(root),
            executor,
            n_workers,
            address,
            progress,
            log,
            bound_experiments,
            bound_problems,
        )


def _run_jobs(
    jobs, root, executor, n_workers, address, progress, log, bound_experiments, bound_problems
):
    from tqdm import tqdm  # lazy: ~40 ms, kept off the command line's start

    (root / "runs").mkdir(parents=True, exist_ok=True)
    store.clean_partial(root)
    todo, skipped, hashes = [], 0, {}
    for job in jobs:
        why = finished_or_why(root / "runs" / job.dirname, job, hashes)
        if why is None:
            skipped += 1
        else:
            todo.append(job)
            if why != "not run":
                log(f"redo   {job.key}: {why}")
    counts = {"done": 0, "failed": 0, "skipped": skipped, "bounds": 0, "bounds_shipped": 0}
    if skipped:
        log(f"{skipped} finished job(s) found in {root}, skipped")
    copied: list[str] = []
    bound_tasks = record_scenarios(jobs, root, bound_experiments, hashes, on_shipped=copied.append)
    if bound_problems is not None:  # a shard computes its own problems' bounds only
        bound_tasks = [t for t in bound_tasks if store.problem_key(t.spec) in bound_problems]
    counts["bounds_shipped"] = len(copied)
    if counts["bounds_shipped"]:
        log(f"{counts['bounds_shipped']} certified bound(s) taken from the package's shipped files")
    n_workers = max(1, min(n_workers or os.cpu_count() or 1, len(todo) + len(bound_tasks)))
    todo = beside(bound_tasks, seed_rounds(todo), n_workers)
    if not todo:
        return counts
    bar = tqdm(total=len(todo), desc="tasks", unit="task", disable=not progress)

    def on_done(summary: dict) -> None:
        if summary["key"].startswith("bounds/"):
            counts["bounds" if summary["status"] == "ok" else "failed"] += 1
        else:
            counts["done" if summary["status"] == "ok" else "failed"] += 1
        for line in [summary_line(summary), *summary.get("warnings", [])]:
            bar.write(line) if progress else log(line)
        bar.update(1)

    try:
        if executor == "local":
            run_local(todo, root, n_workers, on_done, HOOKS)
        else:  # "ray": checked by run_jobs
            run_ray(todo, root, n_workers, address, on_done, HOOKS)
    finally:
        bar.close()
    return counts


def beside(bound_tasks: list, jobs: list, n_workers: int) -> list:
    """The run order of bound tasks and jobs: the bounds (minutes each) go beside the jobs,
    not before them, so a run prints its first results at once: with n workers the first
    bound is queued after n jobs and each further one after n more jobs (one worker: a
    bound after every job). Bounds left when the jobs run out come last. Bounds that ship
    with the package (:func:`record_scenarios`) are no tasks at all."""
    jobs_before = max(1, n_workers)
    out, queue = [], list(bound_tasks)
    for i, job in enumerate(jobs, start=1):
        out.append(job)
        if queue and i % jobs_before == 0:
            out.append(queue.pop(0))
    return out + queue


def record_fingerprint(record: store.Record) -> dict:
    """What must agree between executors: job, status, metrics, per-slot arrays."""
    keep = ("key", "config_hash", "status", "metrics", "per_slot", "final_rates_bps", "error")
    return {k: getattr(record, k) for k in keep}


def plan_digest(job_dir: Path) -> str:
    """sha256 of the stored plan arrays."""
    with np.load(Path(job_dir) / store.PLAN) as data:
        h = hashlib.sha256(data["positions"].tobytes())
        h.update(data["tx_power_w"].tobytes())
    return h.hexdigest()
