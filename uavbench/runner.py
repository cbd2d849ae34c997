"""Profiles -> jobs (method x scenario x seed), run on a process pool or on Ray.

A profile (YAML in ``uavbench/profiles/`` or any path) is a list of
experiments; each is the product of its methods, scenarios and seeds::

    name: quick
    budget: quick                 # default budget of every method
    seeds: [0, 1]
    experiments:
      - name: main
        methods: all              # every installed registered method, or a list:
        #   - opso
        #   - {method: matd3, label: matd3-ckm, config: {init: ckm}, budget: paper}
        scenarios:
          - paper
          - {scenario: paper, label: paper-u4, user_seed: 4, n_uavs: 4}
          #   also: overrides: {system: {zeta_e: 0}}
        method_config:            # optional: config for a method wherever it appears
          matd3: {train_scenario: paper}
        bounds: true              # optional: certified EE bounds of its problems,
        #   computed once per problem beside the jobs (uavbench.references); open loop only
      - name: robustness
        closed_loop: true         # the closed-loop track (uavbench.closedloop)
        methods:
          - {method: loiter, label: loiter-track, controller: track}  # replay | track |
          - gpso                  # replan; default: replan where the method has it
        scenarios:
          - {scenario: paper, label: wind-3, disturbance: wind, level: 3,
             overrides: {disturbances: {wind: {mean_mps: [3, 0]}}}}

``--experiments``, ``--methods``, ``--scenarios`` (names or labels) and
``--seeds`` narrow a profile. A
method named by a profile but absent from this installation is skipped with
a note, so a profile works with any subset of methods.

Each job runs in its own worker process and writes its own record (see
:mod:`uavbench.store`); a failing job is recorded as failed and the rest go
on. Records from the local pool and from Ray are identical up to wall times.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import time
import traceback
import warnings
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from . import store
from .settings import as_dict, changed_fields, json_form
from .yamlio import safe_load_unique

PROFILE_DIR = Path(__file__).parent / "profiles"


class ProfileError(ValueError):
    """A profile file that is not a valid profile."""


def available_profiles() -> list[str]:
    """Names of the shipped run profiles."""
    return sorted(p.stem for p in PROFILE_DIR.glob("*.yaml"))


# --------------------------------------------------------------------------- jobs


@dataclass(frozen=True)
class Job:
    """One run: a method (with config and budget) on one scenario with one seed."""

    experiment: str
    method: str
    label: str
    config: dict = field(default_factory=dict)
    budget: Any = "quick"
    scenario: str = "paper"
    scenario_label: str = "paper"
    user_seed: int | None = None
    overrides: dict | None = None
    n_uavs: int | None = None
    seed: int = 0
    controller: str | None = None
    """Closed-loop track: replay | track | replan | auto (replan where the method has a
    feedback form, else replay); None = the open-loop static benchmark."""
    disturbance: str | None = None
    """Closed-loop sweeps: the disturbance this scenario entry varies (report grouping)."""
    level: float | None = None
    """... and its level, in the disturbance's own unit."""

    @property
    def config_hash(self) -> str:
        """Hash of everything that defines the job (the closed-loop fields only when set,
        so that open-loop jobs keep the hashes they had before the track existed)."""
        fields = {k: v for k, v in asdict(self).items() if v is not None or k not in _LOOP}
        blob = json.dumps(fields, sort_keys=True, default=str)
        return hashlib.sha256(blob.encode()).hexdigest()[:10]

    @property
    def key(self) -> str:
        """Readable identity: experiment/label/scenario/seed."""
        return f"{self.experiment}/{self.label}/{self.scenario_label}/seed{self.seed}"

    @property
    def dirname(self) -> str:
        """The job's directory name in the store."""
        return store.job_dirname(self.key, self.config_hash)

    def load_scenario(self):
        """The job's scenario, with its user seed and overrides."""
        return load_spec(scenario_spec(self))


# --------------------------------------------------------------------------- profiles

_LOOP = ("controller", "disturbance", "level")
_PROFILE_KEYS = {"name", "description", "budget", "seeds", "experiments"}
_EXPERIMENT_KEYS = {
    "name",
    "methods",
    "scenarios",
    "seeds",
    "budget",
    "method_config",
    "bounds",
    "closed_loop",
    "tune",
}
_METHOD_KEYS = {"method", "label", "config", "budget", "controller", "seeds"}
_SCENARIO_KEYS = {"scenario", "label", "user_seed", "overrides", "n_uavs", "disturbance", "level"}
CONTROLLER_CHOICES = ("replay", "track", "replan", "auto")


def load_profile(name_or_path: str | Path) -> dict:
    """Read and validate a profile (shipped name or path)."""
    path = Path(name_or_path)
    if not (path.suffix in (".yaml", ".yml") or path.exists()):
        path = PROFILE_DIR / f"{name_or_path}.yaml"
        if not path.is_file():
            raise ProfileError(
                f"unknown profile {str(name_or_path)!r}; shipped: {', '.join(available_profiles())}"
            )
    if not path.is_file():
        raise ProfileError(f"profile file not found: {path}")
    try:
        raw = safe_load_unique(path.read_text())
    except yaml.YAMLError as exc:
        raise ProfileError(f"{path}: not valid YAML ({exc})") from exc
    except UnicodeDecodeError as exc:
        raise ProfileError(f"{path}: not a UTF-8 text file ({exc.reason})") from None
    _check_keys(raw, "profile", _PROFILE_KEYS, {"name", "experiments"})
    if not isinstance(raw["name"], str):
        raise ProfileError(f"profile.name must be a name, got {raw['name']!r}")
    if not isinstance(raw["experiments"], list) or not raw["experiments"]:
        raise ProfileError("profile: experiments must be a non-empty list")
    _seeds(raw.get("seeds", [0]), "profile.seeds")
    for i, exp in enumerate(raw["experiments"]):
        where = f"experiments[{i}]"
        _check_keys(exp, where, _EXPERIMENT_KEYS, {"name", "methods", "scenarios"})
        if not isinstance(exp["name"], str):
            raise ProfileError(f"{where}.name must be a name, got {exp['name']!r}")
        if exp["methods"] != "all":
            if not isinstance(exp["methods"], list):
                raise ProfileError(f"{where}.methods must be 'all' or a list")
            _check_entries(exp["methods"], f"{where}.methods", _METHOD_KEYS, "method")
        if not isinstance(exp["scenarios"], list) or not exp["scenarios"]:
            raise ProfileError(f"{where}.scenarios must be a non-empty list")
        _check_entries(exp["scenarios"], f"{where}.scenarios", _SCENARIO_KEYS, "scenario")
        if "seeds" in exp:
            _seeds(exp["seeds"], f"{where}.seeds")
        for j, entry in enumerate(exp["methods"] if exp["methods"] != "all" else []):
            if isinstance(entry, dict) and "seeds" in entry:  # a deterministic method: fewer
                _seeds(entry["seeds"], f"{where}.methods[{j}].seeds")
        method_config = exp.get("method_config", {})
        if not isinstance(method_config, dict) or not all(
            isinstance(v, dict) for v in method_config.values()
        ):
            raise ProfileError(
                f"{where}.method_config must map method names to configs (mappings), "
                f"got {method_config!r:.60}"
            )
        _check_method_config(method_config, exp["methods"], where)
        if not isinstance(exp.get("bounds", False), bool):
            raise ProfileError(f"{where}.bounds must be true or false")
        if exp.get("bounds", False) and exp.get("closed_loop", False):
            raise ProfileError(
                f"{where}: bounds: true needs an open-loop experiment; the certified bounds "
                "hold for the undisturbed world only (bound its calm scenarios in one)"
            )
        _check_closed_loop(exp, where)
    return raw


def _level(value) -> float | None:
    """A level as a finite float (YAML 1.1 reads ``9.6e8`` as a string), None if not one."""
    if isinstance(value, bool):
        return None
    try:
        level = float(value)
    except (TypeError, ValueError):
        return None
    return level if np.isfinite(level) else None


def _check_closed_loop(exp: dict, where: str) -> None:
    """``closed_loop`` is a bool; ``controller`` (methods) and ``disturbance`` / ``level``
    (scenarios) belong to closed-loop experiments and have the right types."""
    loop = exp.get("closed_loop", False)
    if not isinstance(loop, bool):
        raise ProfileError(f"{where}.closed_loop must be true or false")
    methods = [] if exp["methods"] == "all" else exp["methods"]
    for j, entry in enumerate(e for e in methods if isinstance(e, dict)):
        if "controller" not in entry:
            continue
        if not loop:
            raise ProfileError(f"{where}.methods[{j}]: controller needs closed_loop: true")
        if entry["controller"] not in CONTROLLER_CHOICES:
            raise ProfileError(
                f"{where}.methods[{j}].controller must be one of {CONTROLLER_CHOICES}, "
                f"got {entry['controller']!r}"
            )
    for j, entry in enumerate(e for e in exp["scenarios"] if isinstance(e, dict)):
        if entry.get("level") is not None and _level(entry["level"]) is None:
            raise ProfileError(f"{where}.scenarios[{j}].level must be a number")
        if "disturbance" in entry and not isinstance(entry["disturbance"], str):
            raise ProfileError(f"{where}.scenarios[{j}].disturbance must be a name")


def _check_entries(entries: list, where: str, allowed: set, name_key: str) -> None:
    """Each entry is a name or a mapping with ``name_key``; mapping values have the right type."""
    for j, entry in enumerate(entries):
        at = f"{where}[{j}]"
        if isinstance(entry, dict):
            _check_keys(entry, at, allowed, {name_key})
            if not isinstance(entry[name_key], str):
                raise ProfileError(f"{at}.{name_key} must be a name")
            if "label" in entry and not isinstance(entry["label"], str):
                raise ProfileError(f"{at}.label must be a name, got {entry['label']!r}")
            for key in ("config", "overrides"):
                if key in entry and not isinstance(entry[key], dict):
                    raise ProfileError(f"{at}.{key} must be a mapping")
            for key in ("user_seed", "n_uavs"):
                value = entry.get(key)
                if value is not None and (
                    isinstance(value, bool) or not isinstance(value, int) or value < 0
                ):
                    raise ProfileError(f"{at}.{key} must be a non-negative integer")
        elif not isinstance(entry, str):
            raise ProfileError(f"{at} must be a name or a mapping")


def _check_keys(block, where, allowed, required) -> None:
    if not isinstance(block, dict):
        raise ProfileError(f"{where} must be a mapping")
    unknown = set(block) - allowed
    if unknown:
        raise ProfileError(f"{where}: unknown key(s) {sorted(unknown)}; allowed: {sorted(allowed)}")
    missing = set(required) - set(block)
    if missing:
        raise ProfileError(f"{where}: missing key(s) {sorted(missing)}")


def _seeds(value, where) -> list[int]:
    if (
        not isinstance(value, list)
        or not value
        or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in value)
    ):
        raise ProfileError(f"{where} must be a non-empty list of non-negative integers")
    return value


def expand_jobs(
    profile: dict,
    methods: list[str] | None = None,
    scenarios: list[str] | None = None,
    seeds: list[int] | None = None,
    experiments: list[str] | None = None,
) -> tuple[list[Job], list[str]]:
    """The profile's jobs, narrowed; returns (jobs, notes about skipped methods)."""
    from .registry import METHODS
    from .registry import methods as installed_methods

    installed = set(installed_methods())
    jobs, notes = [], []
    seen = {"methods": set(), "scenarios": set(), "seeds": set()}  # in the experiments kept
    names = [e["name"] for e in profile["experiments"]]
    for wanted in experiments or []:
        if wanted not in names:
            raise ProfileError(
                f"profile {profile['name']!r} has no experiment {wanted!r}; "
                f"it has {', '.join(names)}"
            )
    for exp in profile["experiments"]:
        if experiments and exp["name"] not in experiments:
            continue
        budget = exp.get("budget", profile.get("budget", "quick"))
        exp_seeds = exp.get("seeds", profile.get("seeds", [0]))
        entries = installed_methods() if exp["methods"] == "all" else exp["methods"]
        for entry in entries:
            m = {"method": entry} if isinstance(entry, str) else entry
            name = m["method"]
            label = m.get("label", name)
            if name not in METHODS:
                raise ProfileError(f"experiment {exp['name']}: unknown method {name!r}")
            seen["methods"] |= {name, label}
            seen["seeds"] |= set(m.get("seeds", exp_seeds))
            seen["scenarios"] |= {n for s in exp["scenarios"] for n in _scenario_names(s)}
            if name not in installed:
                notes.append(f"skipped {label}: method {name!r} is not installed")
                continue
            if methods and name not in methods and label not in methods:
                continue
            for s in exp["scenarios"]:
                sc = {"scenario": s} if isinstance(s, str) else s
                sc_label = sc.get("label", sc["scenario"])
                if scenarios and sc_label not in scenarios and sc["scenario"] not in scenarios:
                    continue
                for seed in m.get("seeds", exp_seeds):
                    if seeds is not None and seed not in seeds:
                        continue
                    jobs.append(
                        Job(
                            experiment=exp["name"],
                            method=name,
                            label=label,
                            config={
                                **exp.get("method_config", {}).get(name, {}),
                                **m.get("config", {}),
                            },
                            budget=m.get("budget", budget),
                            scenario=sc["scenario"],
                            scenario_label=sc_label,
                            user_seed=sc.get("user_seed"),
                            overrides=sc.get("overrides"),
                            n_uavs=sc.get("n_uavs"),
                            seed=seed,
                            controller=m.get("controller", "auto")
                            if exp.get("closed_loop", False)
                            else None,
                            disturbance=sc.get("disturbance"),
                            level=None if sc.get("level") is None else _level(sc["level"]),
                        )
                    )
    for option, wanted in (("methods", methods), ("scenarios", scenarios), ("seeds", seeds)):
        missing = [w for w in wanted or [] if w not in seen[option]]
        if missing:
            raise ProfileError(
                f"--{option}: {', '.join(map(str, missing))} not in the selected experiments "
                f"of profile {profile['name']!r} (they have "
                f"{', '.join(map(str, sorted(seen[option], key=str)))})"
            )
    keys = [j.key for j in jobs]
    dupes = {k for k in keys if keys.count(k) > 1}
    if dupes:
        raise ProfileError(f"profile has duplicate jobs (give them labels): {sorted(dupes)[:3]}")
    return jobs, sorted(set(notes))


def _scenario_names(entry) -> set[str]:
    """The names a ``--scenarios`` filter may give for a profile's scenario entry."""
    if isinstance(entry, str):
        return {entry}
    return {entry["scenario"], entry.get("label", entry["scenario"])}


def bound_experiments(profile: dict) -> set[str]:
    """Names of the profile's experiments with ``bounds: true``."""
    return {e["name"] for e in profile["experiments"] if e.get("bounds", False)}


def validate_jobs(jobs: list[Job]) -> None:
    """Check everything that can be checked before any work starts, naming the job:
    seeds, each method's budget and settings, every scenario (with its user seed and
    overrides), the fleet size against K, and a learner's training scenario. Raises
    :class:`ProfileError` (a ValueError: one line and exit 2 on the command line)."""
    from .registry import get_method
    from .scenario import load_scenario

    scenarios: dict[str, Any] = {}
    for job in jobs:
        where = f"{job.key}"
        if (
            isinstance(job.seed, bool)
            or not isinstance(job.seed, int)
            or not 0 <= job.seed <= MAX_SEED
        ):
            raise ProfileError(
                f"{where}: the seed must be an integer from 0 to {SEED_LIMIT_TEXT}, "
                f"got {job.seed!r}"
            )
        try:
            settings = get_method(job.method).resolve_budget(job.budget, job.config)
        except ValueError as exc:
            raise ProfileError(f"{where}: {exc}") from None
        key = store.problem_key(asdict(job))
        if key not in scenarios:
            try:
                scenarios[key] = job.load_scenario()
            except ValueError as exc:
                raise ProfileError(f"{where}: scenario {job.scenario!r}: {exc}") from None
        sc = scenarios[key]
        _check_job_loop(job, sc, where)
        if job.n_uavs is not None and not 1 <= job.n_uavs <= sc.n_users:
            raise ProfileError(
                f"{where}: n_uavs must be between 1 and the K = {sc.n_users} users, "
                f"got {job.n_uavs}"
            )
        _check_train_disturbances(settings, sc, where)
        train = getattr(settings, "train_scenario", None)
        if train is not None and train not in scenarios:
            try:
                scenarios[train] = load_scenario(train)
            except ValueError as exc:
                raise ProfileError(f"{where}: train_scenario {train!r}: {exc}") from None


def _check_method_config(method_config: dict, entries, where: str) -> None:
    """Every ``method_config`` key is a registered method the experiment runs (a config for
    a method it does not run, or a misspelt name, would be dropped without a word)."""
    from .registry import METHODS

    if entries == "all":
        runs = set(METHODS)
    else:
        runs = {e if isinstance(e, str) else e.get("method") for e in entries}
    for name in method_config:
        if name not in METHODS:
            raise ProfileError(f"{where}.method_config: unknown method {name!r}")
        if name not in runs:
            raise ProfileError(
                f"{where}.method_config: {name!r} is not a method of this experiment "
                f"(it runs {', '.join(sorted(runs))})"
            )


MAX_SEED = 2**63 - 1
"""Largest method seed: torch's manual_seed takes a signed 64-bit integer."""
SEED_LIMIT_TEXT = "2**63 - 1"


def _check_train_disturbances(settings, scenario, where: str) -> None:
    """A learner's ``train_disturbances`` must be a valid disturbances section."""
    from .scenario import with_disturbances, without_disturbances

    extra = getattr(settings, "train_disturbances", None)
    if extra is None:
        return
    try:
        with_disturbances(without_disturbances(scenario), extra)
    except ValueError as exc:
        raise ProfileError(f"{where}: train_disturbances: {exc}") from None


def _check_job_loop(job: Job, scenario, where: str) -> None:
    """A disturbed scenario needs the closed-loop track, and ``replan`` a method with a
    feedback form."""
    from .registry import get_method

    if job.controller is None and scenario.disturbances.any:
        raise ProfileError(
            f"{where}: scenario {job.scenario_label!r} has disturbances; put it in an "
            "experiment with closed_loop: true"
        )
    if job.controller == "replan" and get_method(job.method).controller is None:
        raise ProfileError(
            f"{where}: {job.method} has no feedback form (controller replan); use replay or track"
        )


def resolved_controller(job: Job) -> str:
    """The job's controller with ``auto`` resolved (replan where the method has one)."""
    from .registry import get_method

    if job.controller != "auto":
        return job.controller
    return "replan" if get_method(job.method).controller is not None else "replay"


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
    from .methods import run_method
    from .plan import plan_identity

    try:
        scenario = job.load_scenario()
        record.provenance = store.provenance(scenario)
        run = run_method if job.controller is None else _closed_loop(resolved_controller(job))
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


def _closed_loop(controller: str):
    from .closedloop import run_closed_loop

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
        "min_tx_power_w": float(result.plan.tx_power_w.min()),
    }
    record.stats = result.stats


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
    from .console import result_words

    if s["status"] == "ok" and "bound" in s:
        bound = s["bound"] / 1e6
        source = "shipped" if s.get("shipped") else f"{s['wall_s']:.1f} s"
        return f"done   {s['key']}: EE upper bound {bound:.4f} Mbit/J ({source})"
    if s["status"] == "ok":
        n_warn = len(s.get("warnings") or [])
        warned = f", {n_warn} kind(s) of warning" if n_warn else ""
        return f"done   {s['key']}: {result_words(s['metrics'])} ({s['wall_s']:.1f} s{warned})"
    return f"FAILED {s['key']}: {s['error']}"


# --------------------------------------------------------------------------- executors


def _worker_init() -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl+C is run-all's: it stops the pool
    _die_with_parent()
    store.code_commit()  # the code this worker imports now, before any later edit
    os.environ["UAVBENCH_PROGRESS"] = "0"  # the runner's bar counts the jobs
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("MKL_NUM_THREADS", "1")


def _die_with_parent() -> None:
    """Linux: have the kernel send this worker SIGTERM when the run-all that started it
    dies (``PR_SET_PDEATHSIG``), so a killed run-all leaves no worker writing into the store
    after its lock is free; elsewhere nothing."""
    import ctypes
    import signal
    import sys

    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        pr_set_pdeathsig = 1
        libc.prctl(pr_set_pdeathsig, int(signal.SIGTERM), 0, 0, 0)
    except (OSError, AttributeError):
        return
    import multiprocessing as mp

    parent = mp.parent_process()  # (not "ppid == 1": run-all may be PID 1 in a container)
    if parent is not None and os.getppid() != parent.pid:  # it died before prctl took effect
        os._exit(1)


def _run_local(jobs: list[Job], root: Path, n_workers: int, on_done) -> None:
    """Run the tasks in a pool of spawned workers. Ctrl+C (or any exception here) cancels
    the tasks not started and stops the workers instead of running every queued task to
    the end. A worker that dies (killed, out of memory) breaks the pool; the tasks not
    done go on in a fresh pool, and a task that was running when a pool broke
    :data:`MAX_CRASHES` times is recorded as crashed (a re-run redoes it). A task whose
    record was written and verifies counts as done, whatever its worker did after."""
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    crashes: dict[str, int] = {}
    todo = list(jobs)
    while todo:
        todo = _run_pool(todo, root, n_workers, on_done, ctx, crashes)


MAX_CRASHES = 2
"""How many broken pools a task may be running in before it is recorded as crashed."""


def _run_pool(tasks, root: Path, n_workers: int, on_done, ctx, crashes: dict) -> list:
    """One pool's run of ``tasks``; returns those to run again after the pool broke."""
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    started = time.time()
    pool = ProcessPoolExecutor(max_workers=n_workers, mp_context=ctx, initializer=_worker_init)
    again, charged = [], False
    try:
        futures = {pool.submit(run_task, task, root): task for task in tasks}
        for fut in as_completed(futures):
            task = futures[fut]
            try:
                result = fut.result()
            except BrokenProcessPool as exc:  # a worker died: this pool runs nothing more
                result = _finished_summary(task, root)
                if result is None and _was_running(task, root, started):
                    charged = True
                    name = _task_name(task)
                    crashes[name] = crashes.get(name, 0) + 1
                    if crashes[name] >= MAX_CRASHES:
                        result = _record_crash(task, root, exc)
                if result is None:
                    again.append(task)
                    continue
            except Exception as exc:  # the task raised in its worker
                result = _finished_summary(task, root) or _record_crash(task, root, exc)
            on_done(result)
    except BaseException:
        _stop_pool(pool)
        raise
    pool.shutdown(wait=True)
    if again and not charged:  # broke with no task running (at start-up, say): count it
        for task in again:  # against every task, so a pool that never runs ends
            crashes[_task_name(task)] = crashes.get(_task_name(task), 0) + 1
        done = [t for t in again if crashes[_task_name(t)] >= MAX_CRASHES]
        for task in done:
            on_done(_record_crash(task, root, RuntimeError("the worker pool broke at start")))
        again = [t for t in again if t not in done]
    return again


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


def _stop_pool(pool) -> None:
    """Cancel the tasks not started and terminate the workers now (the executor has no
    public way to stop a running task; its worker processes are ``pool._processes``)."""
    workers = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in workers:
        proc.terminate()
    for proc in workers:
        proc.join(timeout=10)


def _require_ray():
    try:
        import ray
    except ImportError:
        raise ValueError("--executor ray needs ray: pip install 'uavbench[ray]'") from None
    return ray


def _run_ray(jobs: list[Job], root: Path, n_workers: int, address: str | None, on_done) -> None:
    ray = _require_ray()
    started = False
    if not ray.is_initialized():
        kwargs = {"address": address} if address else {"num_cpus": n_workers}
        ray.init(include_dashboard=False, log_to_driver=False, **kwargs)
        started = True
    try:
        remote = ray.remote(num_cpus=1)(run_task)
        pending = {remote.remote(job, str(root)): job for job in jobs}
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            job = pending.pop(done[0])
            try:
                result = ray.get(done[0])
            except Exception as exc:
                result = _finished_summary(job, root) or _record_crash(job, root, exc)
            on_done(result)
    finally:
        if started:
            ray.shutdown()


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


def scenario_spec(job: Job) -> dict:
    """What defines a job's problem (:func:`store.problem_spec`)."""
    return store.problem_spec(asdict(job))


@dataclass(frozen=True)
class BoundTask:
    """Compute one problem's references (certified bounds, power sweep) into the store."""

    spec: dict
    """The problem, as :func:`scenario_spec` gives it."""
    label: str
    """The scenario label of the first job that asked for it (for messages)."""
    key: str
    """:func:`uavbench.references.bound_key` of the problem: its file name in the store."""

    @property
    def name(self) -> str:
        """Readable identity."""
        return f"bounds/{self.label}"


def load_spec(spec: dict):
    """The scenario of a :func:`scenario_spec`."""
    from .scenario import load_scenario

    return load_scenario(spec["scenario"], user_seed=spec["user_seed"], overrides=spec["overrides"])


def record_scenarios(
    jobs: list[Job],
    root: Path,
    bound_experiments: frozenset[str] | set[str] = frozenset(),
    hashes: dict | None = None,
    use_shipped: bool = True,
) -> list[BoundTask]:
    """Write each distinct problem's TAKM and CKM deployments (the same M) to the store,
    once, for the report's maps and clustering facts; returns the bound tasks still to
    compute, one per problem a job of ``bound_experiments`` runs on (problems that share a
    bound key share the task). Facts whose bound key was made by other bound code
    (``bound_version`` is not :data:`~uavbench.bounds.BOUND_VERSION`) are made again, so
    the bound is recomputed under its new key. A scenario that cannot be loaded or
    deployed is skipped here; its jobs record the error. ``hashes``: the scenario-hash
    cache of :func:`current_scenario_hash`, shared with the caller's checks. A bound that
    ships with the package (:func:`~uavbench.references.shipped_references`, same key) is
    copied into the store instead of computed, unless ``use_shipped`` is False."""
    from .bounds import BOUND_VERSION
    from .references import shipped_references

    existing = {store.problem_key(f["spec"]): f for f in store.read_scenario_facts(root)}
    stored_bounds = set(store.read_references(root))
    shipped = shipped_references() if use_shipped else {}
    hashes = {} if hashes is None else hashes
    wants_bound = {store.problem_key(asdict(j)) for j in jobs if j.experiment in bound_experiments}
    tasks: dict[str, BoundTask] = {}
    seen = set()
    for job in jobs:
        spec = scenario_spec(job)
        key = store.problem_key(spec)
        if key in seen:
            continue
        seen.add(key)
        facts = existing.get(key)
        stale_bound = facts is not None and facts.get("bound_version") != BOUND_VERSION
        now = current_scenario_hash(job, hashes)
        edited = facts is not None and now is not None and facts.get("scenario_hash") != now
        if (
            facts is None
            or edited
            or (key in wants_bound and ("bound_key" not in facts or stale_bound))
        ):
            facts = _problem_facts(job, with_bound_key=key in wants_bound)
            if facts is None:
                continue
            label = re.sub(r"[^A-Za-z0-9._-]", "_", job.scenario_label).lstrip(".")[:60]
            name = f"{label or 'scenario'}-{hashlib.sha256(key.encode()).hexdigest()[:8]}"
            store.write_scenario_facts(root, name, facts)
        bkey = facts.get("bound_key")
        if key in wants_bound and bkey in shipped and bkey not in stored_bounds:
            store.write_references(root, {**shipped[bkey], "shipped": True})  # computed once
            stored_bounds.add(bkey)
        if key in wants_bound and facts["bound_key"] not in stored_bounds:
            tasks.setdefault(
                facts["bound_key"], BoundTask(spec, job.scenario_label, facts["bound_key"])
            )
    return list(tasks.values())


def _problem_facts(job: Job, with_bound_key: bool) -> dict | None:
    """A job's problem: spec, scenario hash, TAKM and CKM deployments (and bound key)."""
    from .bounds import BOUND_VERSION, BoundSettings
    from .deploy import DEPLOY_SEED, DeploymentError, deploy
    from .references import bound_key
    from .scenario import ScenarioError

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
    if with_bound_key:
        facts["bound_key"] = bound_key(sc, takm, BoundSettings())
        facts["bound_version"] = BOUND_VERSION
    return facts


def run_bound_task(task: BoundTask, root: str | Path) -> dict:
    """Compute and store one problem's references; never raises. Returns a summary."""
    from .bounds import BoundSettings
    from .methods import make_problem
    from .references import compute_references

    t0 = time.perf_counter()
    try:
        sc = load_spec(task.spec)
        problem = make_problem(sc, n_uavs=task.spec["n_uavs"])
        refs = compute_references(sc, problem, BoundSettings())
        if refs["key"] != task.key:
            raise RuntimeError(f"bound key changed from {task.key} to {refs['key']}")
        store.write_references(Path(root), {**refs, "spec": task.spec, "label": task.label})
        bound = refs["bounds"]["reachable"]["value"]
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


def finished_or_why(
    job_dir: Path, job: Job | None = None, hashes: dict | None = None
) -> str | None:
    """None for a job whose record is ok and verifies (:func:`store.verify_record`), else
    why it must run: "not run", "failed before", what is wrong with its files, or (given
    the ``job``) that it is not this job's record, that its scenario changed since it ran
    (its content hash), or that its method's resolved settings are no longer those it ran
    with. ``hashes`` caches the scenarios' hashes over many calls
    (:func:`current_scenario_hash`)."""
    try:
        rec = store.read_record(job_dir)
    except store.StoreError as exc:
        return str(exc)
    if rec is None:
        return "not run"
    if not rec.ok:
        return "failed before"
    why = store.verify_record(rec)  # also: the record is its folder's job's
    if why is not None or job is None:
        return why
    ran_on = (rec.provenance or {}).get("scenario_hash")
    now = current_scenario_hash(job, {} if hashes is None else hashes)
    if ran_on and now and ran_on != now:
        return f"its scenario changed since it ran (hash {ran_on[:12]} -> {now[:12]})"
    return stale_settings(rec, job)


def current_scenario_hash(job: Job, cache: dict) -> str | None:
    """The content hash of the job's scenario as it loads today (None when it does not
    load: the job records that error when it runs); ``cache`` maps problem keys to it."""
    key = store.problem_key(asdict(job))
    if key not in cache:
        try:
            cache[key] = job.load_scenario().hash
        except (ValueError, OSError):
            cache[key] = None
    return cache[key]


def stale_settings(rec: store.Record, job: Job) -> str | None:
    """Why a finished record is stale: the settings its job resolves to today (its
    method's budget in this code, or a re-tuned budget) differ from those the record ran
    with, e.g. a budget value changed in a method's spec. The job hash covers the job's
    definition (method, budget name, config), not what a named budget holds, so this is
    what re-runs such a job. A setting added after the record was written counts as
    unchanged at its default (the record ran before it existed, i.e. without it). None
    when they agree, or for a record without settings."""
    from .registry import get_method

    ran = (rec.stats or {}).get("settings")
    if ran is None:
        return None
    try:
        spec = get_method(job.method)
        now = as_dict(spec.resolve_budget(job.budget, job.config))
        defaults = as_dict(spec.settings_type())
    except ValueError:  # validate_jobs reports a job that no longer resolves
        return None
    changed = changed_fields(ran, now, defaults)
    if not changed:
        return None
    ran, now = json_form(ran), json_form(now)
    first = changed[0]
    return (
        f"its settings changed since it ran ({len(changed)} field(s), e.g. {first}: "
        f"{ran.get(first)!r} -> {now.get(first)!r})"
    )


def stale_record(rec: store.Record) -> str | None:
    """:func:`stale_settings` of a record against the job it records (method, budget and
    config as it ran): what the report asks of a store it did not run."""
    from types import SimpleNamespace

    job = SimpleNamespace(
        method=rec.job["method"], budget=rec.job.get("budget"), config=rec.job.get("config")
    )
    return stale_settings(rec, job)


def run_jobs(
    jobs: list[Job],
    root: str | Path,
    executor: str = "local",
    n_workers: int | None = None,
    address: str | None = None,
    progress: bool = True,
    log=print,
    bound_experiments: frozenset[str] | set[str] = frozenset(),
    wait: bool = False,
) -> dict:
    """Run the jobs not yet finished, in :func:`seed_rounds`, and beside them
    (:func:`beside`) the bound tasks (:class:`BoundTask`) of the problems that jobs of
    ``bound_experiments`` run on and whose bound is neither stored nor shipped; returns
    counts {done, failed, skipped, bounds (computed), bounds_shipped (copied from the
    package)}. The store is locked meanwhile (:func:`store.locked`; ``wait`` queues
    behind another run)."""
    if isinstance(n_workers, bool) or (
        n_workers is not None and not (isinstance(n_workers, int) and n_workers >= 1)
    ):
        raise ValueError(f"--jobs must be an integer >= 1, got {n_workers!r}")
    if executor not in ("local", "ray"):
        raise ValueError(f"executor must be 'local' or 'ray', got {executor!r}")
    if executor == "ray":
        _require_ray()
    with store.locked(Path(root), wait=wait):
        return _run_jobs(
            jobs, Path(root), executor, n_workers, address, progress, log, bound_experiments
        )


def _run_jobs(jobs, root, executor, n_workers, address, progress, log, bound_experiments):
    from tqdm import tqdm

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
    stored = set(store.read_references(root))
    bound_tasks = record_scenarios(jobs, root, bound_experiments, hashes)
    counts["bounds_shipped"] = len(set(store.read_references(root)) - stored)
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
            _run_local(todo, root, n_workers, on_done)
        else:  # "ray": checked by run_jobs
            _run_ray(todo, root, n_workers, address, on_done)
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


def seed_rounds(jobs: list[Job]) -> list[Job]:
    """The jobs in rounds: the first seed still to run of every method and scenario, then
    the second, and so on. A long profile filled over several sessions thus stops with every method
    at about as many seeds as the others (and a one-seed report of everything after the
    first round), not with the first experiments complete and the last ones empty.

    Within a round, experiments keep their profile order and each runs scenario by
    scenario (every method on its first scenario, then on its second). Jobs that share
    a cached artefact, a sweep's levels sharing one policy or offline solve, then sit a
    whole scenario apart: the first has usually finished, and stored it, before a
    parallel worker starts the next, instead of both computing it at once."""
    seen: dict[tuple, list[int]] = {}
    first: dict[tuple, int] = {}
    keys = []
    for job in jobs:
        seeds = seen.setdefault((job.experiment, job.label, job.scenario_label), [])
        if job.seed not in seeds:
            seeds.append(job.seed)
        exp = first.setdefault(("experiment", job.experiment), len(first))
        scen = first.setdefault(("scenario", job.experiment, job.scenario_label), len(first))
        method = first.setdefault(("method", job.experiment, job.label), len(first))
        keys.append((seeds.index(job.seed), exp, scen, method))
    order = sorted(range(len(jobs)), key=lambda i: keys[i])
    return [jobs[i] for i in order]


def progress_rows(jobs: list[Job], root: str | Path) -> list[dict]:
    """What a run-all on ``root`` has left, per experiment and method label (``--dry-run``):
    jobs, finished (ok, verified and not stale, as :func:`finished_or_why` decides), left,
    and the measured job wall time of the finished ones (mean, s; None when none has
    finished). Reads the store only: nothing runs and nothing is written."""
    root = Path(root)
    groups: dict[tuple[str, str], dict] = {}
    hashes: dict = {}
    for job in jobs:
        row = groups.setdefault(
            (job.experiment, job.label),
            {"experiment": job.experiment, "method": job.label, "jobs": 0, "finished": 0},
        )
        row["jobs"] += 1
        walls = row.setdefault("_walls", [])
        if finished_or_why(root / "runs" / job.dirname, job, hashes) is None:
            row["finished"] += 1
            walls.append(store.read_record(root / "runs" / job.dirname).wall_s)
    rows = []
    for row in groups.values():
        walls = [w for w in row.pop("_walls") if w is not None]
        mean = float(np.mean(walls)) if walls else None
        left = row["jobs"] - row["finished"]
        rows.append(
            {
                **row,
                "left": left,
                "mean_job_s": mean,
                "left_est_s": None if mean is None else left * mean,
            }
        )
    return rows


def progress_text(rows: list[dict], n_workers: int) -> str:
    """``--dry-run``'s table and totals. The estimate extrapolates each group's measured
    mean to its jobs left; groups with nothing finished are counted, not guessed."""

    def hours(seconds: float) -> str:
        return f"{seconds / 3600:.1f} h"

    head = f"{'experiment':16s} {'method':22s} {'jobs':>5s} {'done':>5s} {'left':>5s}"
    lines = [head + f" {'mean job':>10s} {'left (est.)':>12s}"]
    for r in rows:
        mean = "-" if r["mean_job_s"] is None else f"{r['mean_job_s']:.1f} s"
        est = "-" if r["left_est_s"] is None else hours(r["left_est_s"])
        lines.append(
            f"{r['experiment']:16s} {r['method']:22s} {r['jobs']:5d} {r['finished']:5d} "
            f"{r['left']:5d} {mean:>10s} {est:>12s}"
        )
    total = sum(r["jobs"] for r in rows)
    done = sum(r["finished"] for r in rows)
    measured = [r for r in rows if r["left_est_s"] is not None]
    est_s = sum(r["left_est_s"] for r in measured)
    unmeasured = sum(r["left"] for r in rows if r["left_est_s"] is None)
    if done == total:
        lines.append(f"{total} job(s): all finished, nothing left to run.")
        return "\n".join(lines)
    if done == 0:
        lines.append(
            f"{total} job(s): none finished yet, so no time to estimate from. "
            "Bound tasks are not counted."
        )
        return "\n".join(lines)
    lines.append(
        f"{total} job(s): {done} finished, {total - done} left. The left jobs of groups with a "
        f"finished run: about {hours(est_s)} of job time ({hours(est_s / n_workers)} on "
        f"{n_workers} worker(s)); {unmeasured} left job(s) in groups with none finished "
        "are not estimated. Bound tasks are not counted."
    )
    return "\n".join(lines)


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
