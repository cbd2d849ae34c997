"""Equal-budget hyper-parameter tuning on Ray Tune with its Optuna searcher (issue: equal
tuning budgets); ``python -m uavbench tune METHOD``.

Every method declares its tunable space next to its settings
(``MethodSpec.search_space``: base settings -> {name: :class:`LogUniform` |
:class:`Uniform` | :class:`Choice`}); a name is a settings field, or a :class:`Choice`
whose options are dicts of fields set together (PSO's particles vs. iterations at a
fixed evaluation count, a network's widths). The declarations need no Ray; :func:`tune`
turns them into a Ray Tune space.

The protocol (docs/architecture.md, "Tuning"):

* a trial runs the method with the trial's settings on every *training* layout (user
  seeds of the scenario, :func:`uavbench.scenario.with_user_seed`) and every *training*
  method seed, and scores the runs by :func:`run_score`; the report scores on held-out
  layouts and seeds (a profile's ``tune:`` block may not share any with its experiment);
* a generated test instance (one with a ``generator:`` block, SPEC 11) is never tuned on:
  the trials run on its *training instance* (:func:`uavbench.generator.training_instance`,
  the same family and knobs at a generator seed of the training range, by default
  ``TRAIN_SEED_MIN``), as the learners' ``train_generator_seed`` does (docs/hard.md);
* trial 0 is the base budget itself (Optuna's ``points_to_evaluate``), so the best trial
  is never worse than the default on the tuning objective;
* every method gets the same budget: ``trials`` and ``time_budget_s`` (Ray Tune's
  ``TuneConfig.time_budget_s``) come from one place (the CLI or the profile's block);
* the best settings, complete (every field), go to ``<store>/tuned/<method>.json`` with
  the trial table and the protocol; ``run --budget tuned`` and a profile's ``budget:
  tuned`` read them (:func:`~uavbench.tuned.resolve_tuned_jobs`). A job's hash then covers the tuned
  values, so a re-tune re-runs its jobs.

With ``jobs = 1`` the trials run one after another and the search is reproducible
(Optuna's sampler is seeded); more concurrent trials finish in an order that can change
what the sampler proposes next.

A tuning is resumable. Its Ray Tune experiment is ``<store>/tune/<method>-<key>``, with
``key`` a hash of the protocol, the base settings and the search space
(:func:`experiment_name`); when that folder holds a restorable experiment (a tuning that
was killed or interrupted), :func:`tune` resumes it with ``Tuner.restore``: its finished
trials are kept, its unfinished ones run again, and Ray Tune carries over the part of
``time_budget_s`` that is left. A trial that crashes (an exception other than the
ValueError a method raises for settings it refuses) is not resumed: it is logged, listed
under ``crashed`` in the tuned file, and left out of the best trial.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from .generator import TRAIN_SEED_MIN, GeneratorError, training_instance, training_seed_error
from .jobs import Job, validate_jobs
from .methods import run_method
from .registry import get_method
from .scenario import Scenario, build_scenario, load_scenario, with_user_seed
from .settings import as_dict, changed_fields, field_names, json_form
from .spaces import Choice, LogUniform, Uniform
from .tuned import (
    TUNED_VERSION,
    TuneError,
    read_tuned,
    write_tuned,
)

REFUSED_SCORE = -1e9
"""The score of a trial whose settings the method refuses (a ValueError): below any run."""


# --------------------------------------------------------------------------- spaces


def space_of(spec, base_settings) -> dict:
    """The method's declared space at ``base_settings``; :class:`TuneError` when it has
    none (hover and loiter have nothing to tune)."""
    if spec.search_space is None:
        raise TuneError(f"{spec.name} has no tunable settings (it declares no search space)")
    space = spec.search_space(base_settings)
    if not space:
        raise TuneError(f"{spec.name}: the search space is empty")
    return space


def _encode(option) -> str:
    return json.dumps(option, sort_keys=True)


def to_ray(space: dict) -> dict:
    """The Ray Tune space of a declared one (choices as JSON strings: Optuna's categorical
    values must be plain scalars)."""
    from ray import tune  # lazy: Ray Tune is an optional extra, slow to import

    out = {}
    for name, dist in space.items():
        if isinstance(dist, LogUniform):
            out[name] = tune.loguniform(dist.low, dist.high)
        elif isinstance(dist, Uniform):
            out[name] = tune.uniform(dist.low, dist.high)
        elif isinstance(dist, Choice):
            out[name] = tune.choice([_encode(o) for o in dist.options])
        else:
            raise TuneError(f"search space entry {name!r}: unknown distribution {dist!r}")
    return out


def decode(space: dict, sample: dict) -> dict:
    """Settings fields of one sampled point (dict-valued choices merged)."""
    params: dict = {}
    for name, dist in space.items():
        value = sample[name]
        if isinstance(dist, Choice):
            value = json.loads(value)
        if isinstance(value, dict):
            params.update(value)
        else:
            params[name] = value
    return params


def default_point(space: dict, base_settings) -> dict | None:
    """The sampled point that reproduces ``base_settings`` (trial 0), or None when a
    choice has no option equal to the base value (or a number lies outside its range)."""
    base = as_dict(base_settings)
    point = {}
    for name, dist in space.items():
        if isinstance(dist, Choice):
            for option in dist.options:
                fields = option if isinstance(option, dict) else {name: option}
                if all(
                    base.get(k) == (list(v) if isinstance(v, tuple) else v)
                    for k, v in fields.items()
                ):
                    point[name] = _encode(option)
                    break
            else:
                return None
        else:
            value = base.get(name)
            if value is None or not dist.low <= value <= dist.high:
                return None
            point[name] = value
    return point


# --------------------------------------------------------------------------- objective


def run_score(metrics) -> float:
    """One run's tuning score: the EE in Mbit/J when the plan is feasible, else minus
    its violation percentages (unsafe slots + rate-violating user-slots + dynamics
    violations per slot), so every feasible run outranks every infeasible one and an
    infeasible run closer to feasibility outranks one farther away."""
    if bool(metrics.feasible):
        return float(metrics.ee) / 1e6
    t = len(metrics.ee_per_slot)
    return -(
        float(metrics.safety_violation_pct)
        + float(metrics.rate_violation_pct)
        + 100.0 * float(metrics.dynamics_violations) / t
    )


@dataclass(frozen=True)
class Protocol:
    """What one tuning run is: the method, the problem, the training layouts and seeds,
    and the budget every method gets alike."""

    method: str
    scenario: str = "paper"
    layouts: tuple[int, ...] = (2, 3)
    """Training user seeds of the scenario (held out from scoring)."""
    seeds: tuple[int, ...] = (100,)
    """Training method seeds (held out from scoring)."""
    n_uavs: int | None = None
    base_budget: str = "quick"
    config: tuple = ()
    """Fixed settings (``key, value`` pairs) on top of the base budget, not tuned."""
    trials: int = 8
    time_budget_s: float | None = None
    search_seed: int = 0
    train_generator_seed: int | None = None
    """The generator seed of the training instance the trials run on, for a generated
    scenario (:func:`tuning_seed`); None: the scenario itself (its other layouts)."""

    def __post_init__(self) -> None:
        if not isinstance(self.trials, int) or isinstance(self.trials, bool) or self.trials < 1:
            raise TuneError(f"trials must be an integer >= 1, got {self.trials!r}")
        budget = self.time_budget_s
        if budget is not None and not (
            isinstance(budget, (int, float))
            and not isinstance(budget, bool)
            and math.isfinite(budget)
            and budget > 0
        ):
            raise TuneError(f"time_budget_s must be a finite number > 0 (or none), got {budget!r}")
        for name in ("layouts", "seeds"):
            values = getattr(self, name)
            if not values or not all(
                isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in values
            ):
                raise TuneError(f"{name} must be a non-empty list of integers >= 0, got {values!r}")
            object.__setattr__(self, name, tuple(values))
        seed = self.search_seed
        if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
            raise TuneError(f"search_seed must be an integer >= 0, got {seed!r}")
        m = self.n_uavs
        if m is not None and (not isinstance(m, int) or isinstance(m, bool) or m < 1):
            raise TuneError(f"n_uavs must be an integer >= 1, got {m!r}")
        if self.train_generator_seed is not None and training_seed_error(self.train_generator_seed):
            raise TuneError(training_seed_error(self.train_generator_seed))

    def as_dict(self) -> dict:
        """JSON-ready fields (``train_generator_seed`` only when set, so that the tuned
        files of scenarios that are not generated keep their protocol)."""
        out = asdict(self)
        out["config"] = dict(self.config)
        out["layouts"], out["seeds"] = list(self.layouts), list(self.seeds)
        if self.train_generator_seed is None:
            del out["train_generator_seed"]
        return out


def tuning_seed(scenario: str, given: int | None) -> int | None:
    """The ``train_generator_seed`` a tuning of ``scenario`` runs with: for a generated
    instance ``given``, by default :data:`~uavbench.generator.TRAIN_SEED_MIN` (it is a
    test instance, so the trials run on a training instance of its family and knobs,
    SPEC 11); None for any other scenario, which may not be given one."""
    generated = isinstance(load_scenario(scenario).config.get("generator"), dict)
    if not generated:
        if given is not None:
            raise TuneError(
                f"train_generator_seed needs a generated scenario (one with a generator: "
                f"block); {scenario} has none"
            )
        return None
    seed = TRAIN_SEED_MIN if given is None else given
    if training_seed_error(seed):
        raise TuneError(training_seed_error(seed))
    return seed


def tuning_scenario(protocol: Protocol) -> Scenario:
    """The scenario the trials run on: the protocol's, or its training instance at
    ``train_generator_seed`` (:func:`uavbench.generator.training_instance`); a generated
    scenario without one is refused (:class:`TuneError`)."""
    base = load_scenario(protocol.scenario)
    if protocol.train_generator_seed is None:
        if isinstance(base.config.get("generator"), dict):  # a test instance: never tuned on
            raise TuneError(
                f"{protocol.scenario} is a generated test instance: tune it on a training "
                "instance (train_generator_seed, tuning_seed)"
            )
        return base
    try:
        return build_scenario(training_instance(base.config, protocol.train_generator_seed))
    except GeneratorError as exc:
        raise TuneError(str(exc)) from None


def objective(protocol: Protocol, params: dict) -> dict:
    """Run the method with ``params`` on every training layout and seed: the mean
    :func:`run_score` and each run's EE, feasibility and score."""
    base = tuning_scenario(protocol)
    config = {**dict(protocol.config), **params, **_quiet(protocol.method)}
    runs = []
    for layout in protocol.layouts:
        scenario = with_user_seed(base, layout)
        for seed in protocol.seeds:
            met = run_method(
                protocol.method,
                scenario,
                seed=seed,
                budget=protocol.base_budget,
                config=config,
                n_uavs=protocol.n_uavs,
            ).metrics
            runs.append(
                {
                    "layout": layout,
                    "seed": seed,
                    "ee": float(met.ee),
                    "feasible": bool(met.feasible),
                    "score": run_score(met),
                }
            )
    return {"score": sum(r["score"] for r in runs) / len(runs), "runs": runs}


def _quiet(method: str) -> dict:
    """Settings that silence a method's own progress bars inside trials (no effect on its
    result), where it has them."""
    names = field_names(get_method(method).settings_type)
    return {"progress": False} if "progress" in names else {}


def base_settings(protocol: Protocol):
    """The settings trial 0 runs: the base budget with the protocol's fixed config."""
    return get_method(protocol.method).resolve_budget(protocol.base_budget, dict(protocol.config))


# --------------------------------------------------------------------------- Ray Tune


def _check_before_ray(protocol: Protocol, root: Path, jobs) -> None:
    """What would otherwise fail inside Ray, or only after every trial: the worker count,
    every training run (scenario and layout, fleet size, settings: the runner's
    :func:`~uavbench.jobs.validate_jobs` on the runs :func:`objective` makes), and an
    output folder that can be written."""
    if not isinstance(jobs, int) or isinstance(jobs, bool) or jobs < 1:
        raise TuneError(f"--jobs must be an integer >= 1, got {jobs!r}")
    runs = [
        Job(
            experiment="tune",
            method=protocol.method,
            label=protocol.method,
            config=dict(protocol.config),
            budget=protocol.base_budget,
            scenario=protocol.scenario,
            scenario_label=f"{protocol.scenario}-u{layout}",
            user_seed=layout,
            n_uavs=protocol.n_uavs,
            seed=seed,
        )
        for layout in protocol.layouts
        for seed in protocol.seeds
    ]
    validate_jobs(runs)
    tuning_scenario(protocol)  # a generated instance's training instance exists
    blocker = next((p for p in (root, *root.parents) if p.exists() and not p.is_dir()), None)
    if blocker is not None:
        raise TuneError(f"cannot use {root} as the output folder: {blocker} is a file")


def tune(
    protocol: Protocol,
    root: str | Path,
    jobs: int = 1,
    address: str | None = None,
    log=print,
) -> dict:
    """Tune one method on Ray Tune (Optuna searcher) and write its tuned budget file;
    returns the file's content."""
    try:
        # lazy: Ray Tune and Optuna are optional extras and take seconds to import
        import ray
        from ray import tune as ray_tune
        from ray.tune.search.optuna import OptunaSearch
    except ImportError as exc:
        raise TuneError(
            f"tuning needs Ray Tune and Optuna ({exc.name} is missing): "
            "pip install 'uavbench[tune]'"
        ) from None
    spec = get_method(protocol.method)
    base = base_settings(protocol)
    space = space_of(spec, base)
    start = default_point(space, base)
    root = Path(root).resolve()
    _check_before_ray(protocol, root, jobs)
    experiment = root / "tune" / experiment_name(protocol, base, space)
    started = False
    if not ray.is_initialized():
        kwargs = {"address": address} if address else {"num_cpus": jobs}
        ray.init(include_dashboard=False, log_to_driver=False, **kwargs)
        started = True
    t0 = time.perf_counter()
    try:
        trainable = ray_tune.with_resources(
            ray_tune.with_parameters(_trial, protocol=protocol, space=space), {"cpu": 1}
        )
        if ray_tune.Tuner.can_restore(experiment):
            log(f"tune {protocol.method}: resuming {experiment}")
            tuner = ray_tune.Tuner.restore(
                str(experiment), trainable, resume_unfinished=True, resume_errored=False
            )
            grid = tuner.fit()
            wall = time.perf_counter() - t0
            return _finish(spec, protocol, space, base, start, grid, root, wall, resumed=True)
        searcher = OptunaSearch(
            points_to_evaluate=[start] if start else None, seed=protocol.search_seed
        )
        tuner = ray_tune.Tuner(
            trainable,
            param_space=to_ray(space),
            tune_config=ray_tune.TuneConfig(
                metric="score",
                mode="max",
                search_alg=searcher,
                num_samples=protocol.trials,
                max_concurrent_trials=jobs,
                time_budget_s=protocol.time_budget_s,
            ),
            run_config=ray_tune.RunConfig(
                name=experiment.name,
                storage_path=str(experiment.parent),
                verbose=0,
                callbacks=[_log_trials(log, protocol)],
            ),
        )
        grid = tuner.fit()
        return _finish(spec, protocol, space, base, start, grid, root, time.perf_counter() - t0)
    finally:
        if started:
            ray.shutdown()


def experiment_name(protocol: Protocol, base, space: dict) -> str:
    """``<method>-<key>``: the Ray Tune experiment of one tuning, keyed by what makes it
    (protocol, base settings, search space), so that running the same tuning again
    resumes it and another tuning starts beside it."""
    made_of = {
        "version": TUNED_VERSION,
        "protocol": protocol.as_dict(),
        "settings": as_dict(base),
        "space": {k: _describe(v) for k, v in space.items()},
    }
    digest = hashlib.sha256(json.dumps(json_form(made_of), sort_keys=True).encode())
    return f"{protocol.method}-{digest.hexdigest()[:12]}"


def _finish(
    spec, protocol, space, base, start, grid, root: Path, wall: float, resumed: bool = False
) -> dict:
    """The tuned file of a finished Ray Tune run: written, and returned. An interrupted
    run (Ray Tune ends ``fit`` gracefully on Ctrl+C) writes nothing: it is resumed next
    time. ``wall`` is this sitting's; ``resumed`` says that earlier ones came first."""
    trials, crashed = _trial_table(grid, space), _crashed_trials(grid, space)
    if _interrupted(grid, protocol, len(trials) + len(crashed)):
        raise TuneError(
            f"{protocol.method}: tuning interrupted after {len(trials)} of {protocol.trials} "
            f"trial(s); run the same command again to resume {grid.experiment_path}"
        )
    if not trials:
        why = f"; {len(crashed)} crashed, first: {crashed[0]['error']}" if crashed else ""
        raise TuneError(f"{protocol.method}: no trial finished (time budget too short?){why}")
    content = _tuned_content(spec, protocol, space, base, start, trials, wall)
    content["crashed"], content["resumed"] = crashed, resumed
    write_tuned(root, protocol.method, content)
    return content


def _trial(config: dict, protocol: Protocol, space: dict) -> None:
    """A Ray Tune trial: decode the point, run :func:`objective`, report."""
    from ray import tune as ray_tune  # lazy: Ray Tune is an optional extra

    params = decode(space, config)
    t0 = time.perf_counter()
    try:
        out = objective(protocol, params)
        ray_tune.report(
            {
                "score": out["score"],
                "runs": json.dumps(out["runs"]),
                "error": "",
                "trial_wall_s": time.perf_counter() - t0,
            }
        )
    except ValueError as exc:  # settings a method refuses: the worst score, not a crash
        ray_tune.report(
            {
                "score": REFUSED_SCORE,
                "runs": "[]",
                "error": f"{type(exc).__name__}: {exc}",
                "trial_wall_s": time.perf_counter() - t0,
            }
        )


def _log_trials(log, protocol: Protocol):
    """A Ray Tune callback that logs one line per finished trial."""
    from ray.tune import Callback  # lazy: Ray Tune is an optional extra

    class LogTrials(Callback):
        done = 0

        def on_trial_result(self, iteration, trials, trial, result, **info) -> None:
            self.done += 1
            log(
                f"tune {protocol.method}: trial {self.done}/{protocol.trials} "
                f"score {result['score']:.4f} ({result['trial_wall_s']:.0f} s)"
            )

        def on_trial_error(self, iteration, trials, trial, **info) -> None:
            log(f"tune {protocol.method}: a trial crashed: {_error_line(trial.error_file)}")

    return LogTrials()


def _trial_table(grid, space: dict) -> list[dict]:
    """The finished trials in the order they started (a restored run lists them in
    another): parameters, score, runs, refusal (if any), wall time."""
    rows = []
    for result in _in_trial_order(grid):
        if result.metrics is None or "score" not in result.metrics:
            continue
        m = result.metrics
        rows.append(
            {
                "params": decode(space, result.config),
                "score": m["score"],
                "runs": json.loads(m["runs"]),
                "error": m["error"] or None,
                "wall_s": m["trial_wall_s"],
            }
        )
    return rows


def _interrupted(grid, protocol: Protocol, ended: int) -> bool:
    """Whether ``fit`` returned before the tuning ended: a trial still pending or running
    (the time budget stops every trial), or fewer trials than asked with no time budget
    (which alone ends a tuning early)."""
    stopped = grid.num_terminated + grid.num_errors
    return stopped < len(grid) or (protocol.time_budget_s is None and ended < protocol.trials)


def _crashed_trials(grid, space: dict) -> list[dict]:
    """The trials that raised (not a refusal, which is scored): parameters and error."""
    return [
        {"params": decode(space, result.config), "error": _error_line(result.error)}
        for result in _in_trial_order(grid)
        if result.error is not None
    ]


def _in_trial_order(grid) -> list:
    """Ray Tune's results in trial order, read off the trial folder's name,
    ``_trial_<run id>_<index>_<tag>`` (any other name sorts first, in Ray's order)."""

    def index(result) -> int:
        parts = Path(result.path).name.removeprefix("_trial_").split("_")
        return int(parts[1]) if len(parts) > 1 and parts[1].isdigit() else -1

    return sorted(grid, key=index)


def _error_line(error) -> str:
    """One line of a trial's error: the exception, or the last line of its error file."""
    if error is None:
        return "unknown error"
    if isinstance(error, BaseException):
        cause = getattr(error, "cause", None) or error  # Ray wraps the trial's exception
        text = f"{type(cause).__name__}: {cause}"
    else:
        try:
            text = Path(error).read_text()
        except OSError:
            text = str(error)
    lines = [line.strip() for line in str(text).strip().splitlines() if line.strip()]
    return lines[-1][:300] if lines else "unknown error"


def _tuned_content(spec, protocol, space, base, start, trials, wall) -> dict:
    best = max(trials, key=lambda r: r["score"])
    settings = spec.resolve_budget(
        protocol.base_budget, {**dict(protocol.config), **best["params"]}
    )
    default = None
    if start is not None:
        wanted = decode(space, start)
        default = next((r for r in trials if r["params"] == wanted), None)
    return {
        "version": TUNED_VERSION,
        "method": spec.name,
        "protocol": protocol.as_dict(),
        "space": {k: _describe(v) for k, v in space.items()},
        "settings": as_dict(settings),
        "best": best,
        "default": default,
        "trials": trials,
        "wall_s": wall,
    }


def _describe(dist) -> dict:
    return {"kind": type(dist).__name__, **{k: v for k, v in asdict(dist).items()}}


# --------------------------------------------------------------------------- the store


def check_held_out(protocol: Protocol, user_seeds: set, seeds: set, where: str) -> None:
    """:class:`TuneError` when a tuning layout or seed is also scored."""
    shared_layouts = sorted(set(protocol.layouts) & user_seeds)
    shared_seeds = sorted(set(protocol.seeds) & seeds)
    if shared_layouts or shared_seeds:
        raise TuneError(
            f"{where}: tuning must not see what is scored; shared user seeds "
            f"{shared_layouts}, method seeds {shared_seeds}"
        )


# --------------------------------------------------------------------------- profiles

TUNE_KEYS = {
    "trials",
    "time_budget_s",
    "layouts",
    "seeds",
    "budget",
    "scenario",
    "search_seed",
    "train_generator_seed",
}


def profile_protocols(profile: dict, jobs: list) -> list[Protocol]:
    """The tuning runs a profile's selected jobs need: one per method with ``budget:
    tuned`` in an experiment with a ``tune:`` block, checked to share no layout or seed
    with what the experiment scores."""
    protocols: dict[str, Protocol] = {}
    for exp in profile["experiments"]:
        block = exp.get("tune")
        if block is None:
            continue
        where = f"experiment {exp['name']}: tune"
        if not isinstance(block, dict) or set(block) - TUNE_KEYS:
            raise TuneError(f"{where}: a mapping with keys from {sorted(TUNE_KEYS)}, got {block!r}")
        mine = [j for j in jobs if j.experiment == exp["name"]]
        tuned = [j for j in mine if j.budget == "tuned"]
        if not tuned:
            continue
        first = tuned[0]
        scored_layouts = {
            j.user_seed if j.user_seed is not None else load_scenario(j.scenario).user_seed
            for j in mine
        }
        scenario = block.get("scenario", first.scenario)
        train_seed = tuning_seed(scenario, block.get("train_generator_seed"))
        for job in tuned:
            protocol = Protocol(
                method=job.method,
                scenario=scenario,
                layouts=tuple(block.get("layouts", (2, 3))),
                seeds=tuple(block.get("seeds", (100,))),
                n_uavs=first.n_uavs,
                base_budget=block.get("budget", "quick"),
                config=tuple(sorted(job.config.items())),
                trials=block.get("trials", 8),
                time_budget_s=block.get("time_budget_s"),
                search_seed=block.get("search_seed", 0),
                train_generator_seed=train_seed,
            )
            check_held_out(protocol, scored_layouts, {j.seed for j in mine}, where)
            known = protocols.get(job.method)
            if known is not None and known != protocol:
                raise TuneError(
                    f"{where}: {job.method} is tuned twice with different settings "
                    f"({dict(known.config)} and {dict(protocol.config)}); one tuned budget "
                    "per method and store"
                )
            protocols[job.method] = protocol
    return list(protocols.values())


def up_to_date(root: str | Path, protocol: Protocol) -> bool:
    """True when the store holds a tuned file made by exactly ``protocol`` that this code
    would still make: over today's search space, with settings equal to what today's base
    budget plus the file's best parameters resolve to. A budget or a settings field that
    changed since (a new field's default, say) makes the tuned settings another algorithm
    than the default budget it is compared with, so the method is tuned again. As for
    finished records (:func:`uavbench.freshness.stale_settings`), a field added since the file
    was written counts as unchanged at its default."""
    try:
        content = read_tuned(root, protocol.method)
    except TuneError:
        return False
    if content.get("protocol") != protocol.as_dict():
        return False
    spec = get_method(protocol.method)
    space = space_of(spec, base_settings(protocol))
    if json_form(content.get("space")) != json_form({k: _describe(v) for k, v in space.items()}):
        return False
    best = (content.get("best") or {}).get("params", {})
    try:
        now = spec.resolve_budget(protocol.base_budget, {**dict(protocol.config), **best})
    except ValueError:  # a best parameter this code no longer accepts
        return False
    return not changed_fields(content["settings"], as_dict(now), as_dict(spec.settings_type()))


def run_profile_tuning(
    profile: dict, jobs: list, root: str | Path, n_jobs: int = 1, address: str | None = None
) -> int:
    """Tune every method :func:`profile_protocols` names that the store lacks (or holds
    from another protocol); returns how many were tuned. Resumable: a finished tuning is
    kept."""
    todo = [p for p in profile_protocols(profile, jobs) if not up_to_date(root, p)]
    for protocol in todo:
        tune(protocol, root, jobs=n_jobs, address=address)
    return len(todo)
