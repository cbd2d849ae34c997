"""Profiles -> jobs (method x scenario x seed): reading, expanding, validating, ordering.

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
        #   computed once per problem beside the jobs (uavbench.references); closed loop:
        #   the realised-world bound (SPEC 11), of a world that depends on the seed (wind,
        #   walking users, random activity) one per world seed its jobs fly (a job's seed
        #   draws its world); or a mapping of BoundSettings fields,
        #   {slot_group: 40, max_boxes: 300}: coarser, still certified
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

:mod:`uavbench.runner` runs the jobs; :mod:`uavbench.freshness` says whether a job's
record is finished and current.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from . import store
from .bounds import BoundSettings
from .fields import PROFILE as F
from .fields import ProfileError
from .registry import METHODS, get_method
from .registry import methods as installed_methods
from .scenario import load_scenario, with_disturbances, without_disturbances
from .yamlio import safe_load_unique

PROFILE_DIR = Path(__file__).parent / "profiles"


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
CONTROLLER_CHOICES = ("replay", "track", "replan", "clairvoyant", "auto")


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
    F.keys(raw, "profile", _PROFILE_KEYS, {"name", "experiments"})
    if not isinstance(raw["name"], str):
        raise ProfileError(f"profile.name must be a name, got {raw['name']!r}")
    if not isinstance(raw["experiments"], list) or not raw["experiments"]:
        raise ProfileError("profile: experiments must be a non-empty list")
    F.seeds(raw.get("seeds", [0]), "profile.seeds")
    for i, exp in enumerate(raw["experiments"]):
        where = f"experiments[{i}]"
        F.keys(exp, where, _EXPERIMENT_KEYS, {"name", "methods", "scenarios"})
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
            F.seeds(exp["seeds"], f"{where}.seeds")
        for j, entry in enumerate(exp["methods"] if exp["methods"] != "all" else []):
            if isinstance(entry, dict) and "seeds" in entry:  # a deterministic method: fewer
                F.seeds(entry["seeds"], f"{where}.methods[{j}].seeds")
        method_config = exp.get("method_config", {})
        if not isinstance(method_config, dict) or not all(
            isinstance(v, dict) for v in method_config.values()
        ):
            raise ProfileError(
                f"{where}.method_config must map method names to configs (mappings), "
                f"got {method_config!r:.60}"
            )
        _check_method_config(method_config, exp["methods"], where)
        _bound_settings(exp.get("bounds", False), f"{where}.bounds")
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
    F.flag(loop, f"{where}.closed_loop")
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
            F.keys(entry, at, allowed, {name_key})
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


def expand_jobs(
    profile: dict,
    methods: list[str] | None = None,
    scenarios: list[str] | None = None,
    seeds: list[int] | None = None,
    experiments: list[str] | None = None,
) -> tuple[list[Job], list[str]]:
    """The profile's jobs, narrowed; returns (jobs, notes about skipped methods)."""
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
        exp_seeds = exp.get("seeds", profile.get("seeds", [0]))
        entries = installed_methods() if exp["methods"] == "all" else exp["methods"]
        for entry in entries:
            m = {"method": entry} if isinstance(entry, str) else entry
            name, label = m["method"], m.get("label", m["method"])
            if name not in METHODS:
                raise ProfileError(f"experiment {exp['name']}: unknown method {name!r}")
            seen["methods"] |= {name, label}
            seen["seeds"] |= set(m.get("seeds", exp_seeds))
            seen["scenarios"] |= {n for s in exp["scenarios"] for n in _scenario_names(s)}
            if name not in installed:
                notes.append(f"skipped {label}: method {name!r} is not installed")
            elif not methods or name in methods or label in methods:
                jobs += _entry_jobs(profile, exp, m, scenarios, seeds)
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


def _entry_jobs(profile: dict, exp: dict, m: dict, scenarios, seeds) -> list[Job]:
    """The jobs of one method entry ``m`` of experiment ``exp``: its scenarios x seeds,
    narrowed by the ``scenarios`` and ``seeds`` filters."""
    name = m["method"]
    budget = m.get("budget", exp.get("budget", profile.get("budget", "quick")))
    config = {**exp.get("method_config", {}).get(name, {}), **m.get("config", {})}
    controller = m.get("controller", "auto") if exp.get("closed_loop", False) else None
    jobs = []
    for s in exp["scenarios"]:
        sc = {"scenario": s} if isinstance(s, str) else s
        sc_label = sc.get("label", sc["scenario"])
        if scenarios and sc_label not in scenarios and sc["scenario"] not in scenarios:
            continue
        for seed in m.get("seeds", exp.get("seeds", profile.get("seeds", [0]))):
            if seeds is not None and seed not in seeds:
                continue
            jobs.append(
                Job(
                    experiment=exp["name"],
                    method=name,
                    label=m.get("label", name),
                    config=dict(config),
                    budget=budget,
                    scenario=sc["scenario"],
                    scenario_label=sc_label,
                    user_seed=sc.get("user_seed"),
                    overrides=sc.get("overrides"),
                    n_uavs=sc.get("n_uavs"),
                    seed=seed,
                    controller=controller,
                    disturbance=sc.get("disturbance"),
                    level=None if sc.get("level") is None else _level(sc["level"]),
                )
            )
    return jobs


def _scenario_names(entry) -> set[str]:
    """The names a ``--scenarios`` filter may give for a profile's scenario entry."""
    if isinstance(entry, str):
        return {entry}
    return {entry["scenario"], entry.get("label", entry["scenario"])}


def bound_experiments(profile: dict) -> dict[str, dict]:
    """The profile's experiments that ask for bounds: name -> the bound settings
    (``bounds: true``: the defaults, {}; ``bounds: {slot_group: 40, ...}``: those fields
    of :class:`~uavbench.bounds.BoundSettings`). Which bounds that makes, one per problem
    or one per (problem, world seed), is :func:`uavbench.runner.wanted_bounds`."""
    out = {}
    for e in profile["experiments"]:
        value = e.get("bounds", False)
        if value:
            out[e["name"]] = {} if value is True else dict(value)
    return out


def _bound_settings(value, where: str) -> None:
    """``bounds:`` is true, false, or a mapping of valid BoundSettings fields."""
    if isinstance(value, dict):
        try:
            BoundSettings(**value)
        except TypeError:
            names = sorted(f.name for f in fields(BoundSettings))
            raise ProfileError(f"{where}: unknown bound setting(s); known: {names}") from None
        except ValueError as exc:
            raise ProfileError(f"{where}: {exc}") from None
    elif not isinstance(value, bool):
        raise ProfileError(f"{where} must be true, false or a mapping of bound settings")


def validate_jobs(jobs: list[Job]) -> None:
    """Check everything that can be checked before any work starts, naming the job:
    seeds, each method's budget and settings, every scenario (with its user seed and
    overrides), the fleet size against K, and a learner's training scenario. Raises
    :class:`ProfileError` (a ValueError: one line and exit 2 on the command line)."""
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
        if getattr(settings, "train_generator_seed", None) is not None and (
            "generator" not in sc.config
        ):
            raise ProfileError(
                f"{where}: train_generator_seed needs a generated scenario (one with a "
                f"generator: block); {job.scenario} has none"
            )
        train = getattr(settings, "train_scenario", None)
        if train is not None and train not in scenarios:
            try:
                scenarios[train] = load_scenario(train)
            except ValueError as exc:
                raise ProfileError(f"{where}: train_scenario {train!r}: {exc}") from None


def _check_method_config(method_config: dict, entries, where: str) -> None:
    """Every ``method_config`` key is a registered method the experiment runs (a config for
    a method it does not run, or a misspelt name, would be dropped without a word)."""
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
    if job.controller != "auto":
        return job.controller
    return "replan" if get_method(job.method).controller is not None else "replay"


def seed_rounds(jobs: list[Job]) -> list[Job]:
    """The jobs in rounds: the first seed still to run of every method and scenario, then
    the second, and so on. A long profile filled over several sessions thus stops with every method
    at about as many seeds as the others (and a one-seed report of everything after the
    first round), not with the first experiments complete and the last ones empty.

    Within a round, experiments keep their profile order and each runs scenario by
    scenario (every method on its first scenario, then on its second). Jobs that share
    a cached artefact (a sweep's levels sharing one policy or offline solve) never run at
    once: the executors hold a job back while another of its group runs
    (:class:`uavbench.executors.GroupQueue`, :func:`uavbench.costs.shared_work_group`)."""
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


def scenario_spec(job: Job) -> dict:
    """What defines a job's problem (:func:`store.problem_spec`)."""
    return store.problem_spec(asdict(job))


def load_spec(spec: dict):
    """The scenario of a :func:`scenario_spec`."""
    return load_scenario(spec["scenario"], user_seed=spec["user_seed"], overrides=spec["overrides"])
