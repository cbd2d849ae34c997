"""Command line: ``python -m uavbench COMMAND`` (see ``--help`` of each command).

User mistakes (a bad scenario, plan, profile, method name or argument) print one
line on stderr and exit with status 2; no traceback (set UAVBENCH_DEBUG=1 to see one).
``run`` and ``run-all`` exit with 1 when a job failed, ``merge`` when it refused a job.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import yaml

from . import cli_parser as _p
from . import generator, pool, store
from .atomic import atomic_write_text
from .bounds import BoundSettings, slot_groups
from .console import metric_texts, result_words
from .costs import progress_rows, progress_text
from .deploy import deploy
from .evaluator import evaluate
from .fields import NUMERIC_STR
from .jobs import (
    MAX_SEED,
    SEED_LIMIT_TEXT,
    Job,
    available_profiles,
    bound_experiments,
    expand_jobs,
    load_profile,
    validate_jobs,
)
from .labels import profile_labels, resolve
from .merge import merge_stores
from .methods import make_problem
from .plan import Plan, identity_mismatch, read_plan_identity
from .progress import progress_bar
from .references import compute_references, main_bound
from .registry import get_method, methods
from .runner import run_job, run_jobs, summary_line
from .scenario import available_scenarios, load_scenario
from .shards import parse_shard, select_shard
from .sim import make_world, seeded_disturbances
from .tuned import TuneError, resolve_tuned_jobs
from .tuning import (
    Protocol,
    base_settings,
    profile_protocols,
    run_profile_tuning,
    space_of,
    tune,
    tuning_seed,
)

USER_ERRORS = (ValueError, OSError)
"""ScenarioError, PlanError, DeploymentError, MethodError, ProfileError, SettingsError and
StoreError are ValueErrors; filesystem problems (a missing or unwritable path, a full
disk) are OSErrors. Anything else, RuntimeError included, is a bug and keeps its
traceback."""


def _one_line(exc: BaseException) -> str:
    """The error as one line; an OSError names its file and the reason."""
    if isinstance(exc, OSError) and exc.filename is not None and exc.strerror:
        return f"cannot use {exc.filename}: {exc.strerror}"
    return " ".join(str(exc).split())


def _print_json(obj) -> None:
    """Strict JSON, as records hold it: numpy values as numbers and lists, a NaN as null
    and an infinity as the string "inf" (:func:`uavbench.store.to_jsonable`)."""
    print(json.dumps(store.to_jsonable(obj), indent=2, allow_nan=False))


def _print_rows(info: dict) -> None:
    """``key  value`` lines, keys aligned, floats to 6 significant digits."""
    width = max(map(len, info)) + 2
    for key, value in info.items():
        shown = f"{value:.6g}" if isinstance(value, float) else value
        print(f"{key:{width}s}{shown}")


# --------------------------------------------------------------------------- commands


def cmd_list(args) -> int:
    info = {
        "methods": methods(),
        "scenarios": available_scenarios(),
        "profiles": available_profiles(),
    }
    labels = profile_labels()
    if args.json:
        _print_json({**info, "labels": {k: asdict(v) for k, v in labels.items()}})
        return 0
    _print_rows({key: ", ".join(names) for key, names in info.items()})
    print("labels (the profiles' names for a method with settings; `run LABEL` runs one):")
    width = max((len(k) for k in labels), default=0)
    for name, label in labels.items():
        print(f"  {name:{width}s}  {label.describe()}")
    return 0


def cmd_scenario_show(args) -> int:
    sc = load_scenario(args.name, user_seed=args.user_seed)
    info = {
        "name": sc.name,
        "version": sc.version,
        "description": sc.description,
        "hash": sc.hash,
        "users": sc.n_users,
        "user_seed": sc.user_seed,
        "area_m": sc.params.area_m,
        "altitude_m": sc.params.altitude_m,
        "threats": [{"center": t.center, "radius_m": t.radius_m} for t in sc.threats],
        "uavs": sc.n_uavs if sc.n_uavs is not None else f"auto (Algorithm 2, cap {sc.max_uavs})",
        "slots": sc.params.n_slots,
        "slot_s": sc.params.slot_s,
    }
    if sc.disturbances.any:
        info["disturbances"] = sc.config["disturbances"]
    if args.csv:
        np.savetxt(args.csv, sc.users, delimiter=",", header="x_m,y_m", comments="", fmt="%.3f")
        info["csv"] = str(args.csv)
    if args.json:
        _print_json(info)
    else:
        _print_rows(info)
    return 0


def cmd_deploy(args) -> int:
    search = {"deploy": {"fleet_search": args.fleet_search}} if args.fleet_search else None
    sc = load_scenario(args.name, user_seed=args.user_seed, overrides=search)
    takm = deploy(sc, seed=args.seed, clustering="takm", n_uavs=args.n_uavs)
    ckm = deploy(sc, seed=args.seed, clustering="ckm", n_uavs=takm.n_uavs)
    if args.fleet_search and takm.fleet_rule != "algorithm2":
        print(
            "note: --fleet-search has no effect here: Algorithm 2 does not run "
            f"(M = {takm.n_uavs}, fleet rule {takm.fleet_rule!r})",
            file=sys.stderr,
        )
    out = {
        "scenario": sc.name,
        "n_uavs": takm.n_uavs,
        "fleet_rule": takm.fleet_rule,
        "fleet_search": sc.deploy.fleet_search if takm.fleet_rule == "algorithm2" else None,
        "takm": takm.to_dict(sc),
        "ckm": ckm.to_dict(sc),
    }
    if args.plot:
        from .report.figures import deployment_map  # lazy: only --plot draws (matplotlib)

        out["plot"] = [str(p) for p in deployment_map(sc, takm.centroids, ckm.centroids, args.plot)]
    if args.json:
        _print_json(out)
        return 0
    rule = f"{takm.fleet_rule}, {out['fleet_search']}" if out["fleet_search"] else takm.fleet_rule
    print(f"{sc.name}: K = {sc.n_users}, M = {takm.n_uavs} ({rule})")
    radii = sc.threat_radii_m + sc.params.d_safe_m
    for label, dep in (("TAKM", takm), ("CKM", ckm)):
        print(f"\n{label}  (SDNU {np.std(dep.cluster_sizes):.2f})")
        print("  uav  centroid (m)            users  distance to threat centres (m)")
        for m in range(dep.n_uavs):
            c = dep.centroids[m]
            dists = "  ".join(
                f"{d:8.1f}{'*' if d < r else ' '}"
                for d, r in zip(dep.threat_distance_m[m], radii, strict=True)
            )
            print(f"  {m:3d}  ({c[0]:8.2f}, {c[1]:8.2f})  {dep.cluster_sizes[m]:5d}  {dists}")
    print("\n* inside r + d_safe")
    if args.plot:
        print(f"plot: {', '.join(out['plot'])}")
    return 0


def cmd_bound(args) -> int:
    if args.jobs < 1:
        raise ValueError(f"--jobs must be >= 1, got {args.jobs}")
    sc = load_scenario(args.name, user_seed=args.user_seed)
    problem = make_problem(sc, n_uavs=args.n_uavs)
    settings = BoundSettings(**pool.POOL_BOUNDS) if args.coarse else BoundSettings()
    static = sc.disturbances.world_is_static
    if static and args.world_seed is not None:
        raise ValueError(f"--world-seed: {sc.name} has one world (no disturbance changes it)")
    n_groups = len(slot_groups(sc.params.n_slots, settings)) if static else None
    bar = progress_bar(n_groups, "bound: slot groups", "groups", show=not args.json)

    def tick(done, total):
        bar.total = total
        bar.update()

    refs = compute_references(
        sc, problem, settings, args.jobs, progress=tick, world_seed=args.world_seed
    )
    bar.close()
    if args.json:
        _print_json(refs)
        return 0
    b = refs["bounds"]
    print(f"{sc.name}: K = {sc.n_users}, M = {problem.n_uavs}, TAKM start")
    for kind in ("single-user", "static", "reachable", "realised"):
        if kind in b:
            print(f"  {kind:12s} {b[kind]['value'] / 1e6:.4f} Mbit/J")
    certified = "static and reachable certify" if static else "realised certifies"
    world = "" if static else " in this world"
    floor = main_bound(refs)["details"]["power_floor_w"]
    print(
        f"{certified} feasible plans{world} from the TAKM start with every power "
        f">= {floor:.4g} W; {refs['wall_s']:.0f} s"
    )
    sw = refs["power_sweep"]
    print("loiter plan, power / P_max -> EE Mbit/J (coverage):")
    for frac, ee, cov in zip(sw["fractions"], sw["ee"], sw["coverage"], strict=True):
        print(f"  {frac:5.3f}  {ee / 1e6:.4f}  ({100 * cov:.1f} %)")
    return 0


def cmd_evaluate(args) -> int:
    """Score a plan file in the world it flew (SPEC 10): the plan's world seed, else
    ``--world-seed``. The text gives EE in Mbit/J in ``run``'s words (the headline of
    :func:`uavbench.console.result_words`), then every metric with its unit; ``--json``
    keeps SI units (bit/J)."""
    sc = load_scenario(args.scenario, user_seed=args.user_seed)
    plan = Plan.load(args.plan)
    why = identity_mismatch(read_plan_identity(args.plan), sc, plan)
    if why is not None and not args.force:
        raise ValueError(f"{args.plan}: {why}; pass --force to score it anyway")
    seed, origin = plan.world_seed, "carried by the plan"
    if args.world_seed is not None and seed is not None and args.world_seed != seed:
        raise ValueError(
            f"{args.plan}: --world-seed {args.world_seed} disagrees with the plan's world seed "
            f"{seed} (the world it flew); leave --world-seed out"
        )
    if seed is None and args.world_seed is not None:
        seed, origin = args.world_seed, "--world-seed"
    seeded = seeded_disturbances(sc)
    if seeded and seed is None:
        raise ValueError(
            f"scenario {sc.name!r} has disturbances ({', '.join(seeded)}) and the plan carries "
            "no world seed: pass --world-seed (a closed-loop job's seed, an env episode's "
            "world_seed) to score the plan in the world it flew"
        )
    if not sc.disturbances.any and args.world_seed is not None:
        print(
            f"note: --world-seed has no effect: scenario {sc.name!r} has no disturbances",
            file=sys.stderr,
        )
    world = None
    if sc.disturbances.world_is_static:
        seed, words = None, "static (the plan's score is the same in every world seed)"
        if not sc.disturbances.any:
            words = f"calm (scenario {sc.name!r} has no disturbances)"
    elif seed is None:
        words = "the scenario's (its disturbances are the same for every world seed)"
    else:
        world, words = make_world(sc, plan.n_uavs, seed), f"seed {seed} ({origin})"
    metrics = evaluate(sc, plan, world).summary()
    if args.json:
        _print_json({"scenario": sc.name, "plan": str(args.plan), "world_seed": seed, **metrics})
        return 0
    shown = {"world": words, **metric_texts(metrics)}
    print(result_words(metrics))
    _print_rows(shown)
    return 0


def _parse_config(pairs: list[str]) -> dict:
    """``key=value`` pairs (every ``--config`` flag's, in order); values parsed as YAML
    scalars (numbers, booleans, strings), and a number YAML 1.1 reads as a string
    (``1e-3``) as a number, as scenario files are read. A key given twice is an error."""
    out = {}
    for pair in pairs or []:
        if "=" not in pair:
            raise ValueError(f"--config expects key=value, got {pair!r}")
        key, value = (part.strip() for part in pair.split("=", 1))
        if not key:
            raise ValueError(f"--config expects key=value, got {pair!r}")
        if key in out:
            raise ValueError(f"--config {key} is given twice")
        try:
            parsed = yaml.safe_load(value)
        except yaml.YAMLError as exc:
            reason = " ".join(str(exc).split())
            raise ValueError(f"--config {key}: {value!r} is not a YAML value ({reason})") from None
        if isinstance(parsed, str) and NUMERIC_STR.match(parsed):
            parsed = float(parsed)
        out[key] = parsed
    return out


def _resolve_label(args) -> tuple[str, dict, str, str | None]:
    """``run``'s method, settings, budget and controller (:func:`uavbench.labels.resolve`)."""
    return resolve(args.method, _parse_config(args.config), args.budget, args.controller)


def cmd_run(args) -> int:
    method, config, budget, controller = _resolve_label(args)
    job = Job(
        experiment="single",
        method=method,
        label=args.method,
        config=config,
        budget=budget,
        scenario=args.scenario,
        scenario_label=args.scenario
        if args.user_seed is None
        else f"{args.scenario}-u{args.user_seed}",
        user_seed=args.user_seed,
        n_uavs=args.n_uavs,
        seed=args.seed,
        controller=controller,
    )
    (job,) = resolve_tuned_jobs([job], args.out)  # --budget tuned: the store's tuned file
    validate_jobs([job])  # seed, method, budget, settings, scenario, M: before any work

    with store.locked(Path(args.out)):
        summary = run_job(job, args.out)
    record = json.loads((Path(args.out) / "runs" / job.dirname / "record.json").read_text())
    if args.json:
        _print_json({k: record.get(k) for k in ("key", "status", "error", "metrics", "stats")})
    else:
        failed = summary["status"] != "ok"  # the FAILED line is the error: on stderr
        print(summary_line(summary), file=sys.stderr if failed else sys.stdout)
        print(f"record: {Path(args.out) / 'runs' / job.dirname}")
    return 0 if summary["status"] == "ok" else 1


def _csv(value: str | None, cast=str, option: str = ""):
    if value is None:
        return None
    try:
        items = [cast(v) for v in value.split(",") if v]
    except ValueError:
        raise ValueError(f"{option} expects comma-separated integers, got {value!r}") from None
    if not items:
        raise ValueError(f"{option} expects a comma-separated list, got {value!r}")
    return items


def cmd_tune(args) -> int:
    protocol = Protocol(
        method=args.method,
        scenario=args.scenario,
        layouts=tuple(_csv(args.layouts, int, "--layouts")),
        seeds=tuple(_csv(args.seeds, int, "--seeds")),
        n_uavs=args.n_uavs,
        base_budget=args.budget,
        config=tuple(sorted(_parse_config(args.config).items())),
        trials=args.trials,
        time_budget_s=args.time_budget_s,
        search_seed=args.search_seed,
        train_generator_seed=tuning_seed(args.scenario, args.train_generator_seed),
    )
    space_of(get_method(protocol.method), base_settings(protocol))  # errors before Ray starts
    content = tune(protocol, args.out, jobs=args.jobs, address=args.address)
    best, default = content["best"], content["default"]
    crashed = content.get("crashed", [])
    print(f"{args.method}: {len(content['trials'])} trial(s) in {content['wall_s']:.0f} s")
    if crashed:
        print(f"{len(crashed)} trial(s) crashed, first: {crashed[0]['error']}")
    if default is not None:
        print(f"default score {default['score']:.4f}")
    print(f"best score    {best['score']:.4f}  {json.dumps(best['params'], sort_keys=True)}")
    print(
        f"tuned budget: {Path(args.out) / 'tuned' / (args.method + '.json')} "
        f"(run --budget tuned --out {args.out})"
    )
    return 0


def cmd_run_all(args) -> int:
    from .report.build import build_report  # lazy: the report package imports pandas

    profile = load_profile(args.profile)
    jobs, notes = expand_jobs(
        profile,
        methods=_csv(args.methods, option="--methods"),
        scenarios=_csv(args.scenarios, option="--scenarios"),
        seeds=_csv(args.seeds, int, "--seeds"),
        experiments=_csv(args.experiments, option="--experiments"),
    )
    for note in notes:
        print(f"note: {note}", file=sys.stderr)
    if not jobs:
        raise ValueError("the profile and filters select no job")
    bound_problems, part = None, ""
    if args.shard is not None:
        k, n = parse_shard(args.shard)
        jobs, bound_problems = select_shard(jobs, k, n)
        part = f" (shard {k}/{n})"
        if not jobs:
            raise ValueError(f"shard {k}/{n} of this profile holds no job; use fewer shards")
    if args.jobs is not None and args.jobs < 1:
        raise ValueError(f"--jobs must be >= 1, got {args.jobs}")
    _check_run_all_flags(args, profile, jobs)
    out = Path(args.out) if args.out else Path("runs") / profile["name"]
    if args.dry_run:
        profile_protocols(profile, jobs)  # the tune: blocks, as a real run checks them
        return _dry_run(profile["name"], jobs, out, args.jobs)
    t0 = time.perf_counter()
    validate_jobs([j for j in jobs if j.budget != "tuned"])  # before any (long) tuning
    with store.locked(out, wait=args.wait):  # refused before hours of tuning; held to the end
        tuned = run_profile_tuning(profile, jobs, out, args.jobs or 1, args.address)
        jobs = resolve_tuned_jobs(jobs, out)  # budget: tuned -> the store's tuned settings
        validate_jobs(jobs)
        print(
            f"profile {profile['name']}{part}: {len(jobs)} job(s) -> {out}"
            + (f" ({tuned} method(s) tuned first)" if tuned else "")
        )
        with_bounds = {} if args.no_bounds else bound_experiments(profile)
        counts = run_jobs(
            jobs,
            out,
            executor=args.executor,
            n_workers=args.jobs,
            address=args.address,
            progress=not args.no_progress,
            bound_experiments=with_bounds,
            wait=args.wait,
            bound_problems=bound_problems,
        )
    print(
        f"{counts['done']} done, {counts['failed']} failed, {counts['skipped']} skipped, "
        f"{counts['bounds']} bound(s) computed"
        + (f", {counts['bounds_shipped']} shipped" if counts["bounds_shipped"] else "")
        + f" in {time.perf_counter() - t0:.0f} s"
    )
    if not args.no_report:
        written = build_report(out, pdf=args.pdf)
        print(f"report: {written['report']}")
    return 1 if counts["failed"] else 0


def _check_run_all_flags(args, profile: dict, jobs) -> None:
    """Refuse a flag that the other flags make do nothing."""
    if args.pdf and args.no_report:
        raise ValueError(
            "--pdf draws the report's figures as PDF; it does nothing with --no-report"
        )
    if args.address and args.executor == "local" and not profile_protocols(profile, jobs):
        raise ValueError(
            "--address names a Ray cluster for --executor ray (or a profile's tuning); "
            "this run has neither"
        )


def _dry_run(name: str, jobs, out: Path, n_workers: int | None) -> int:
    """``run-all --dry-run``: what the store has left, and nothing else."""
    try:
        jobs = resolve_tuned_jobs(jobs, out)
    except TuneError as exc:  # not tuned yet: those jobs count as not run
        print(f"note: {exc}", file=sys.stderr)
    validate_jobs([j for j in jobs if j.budget != "tuned"])
    print(f"profile {name}: {len(jobs)} job(s) -> {out} (dry run: nothing runs)")
    print(progress_text(progress_rows(jobs, out), n_workers or os.cpu_count() or 1))
    return 0


def cmd_merge(args) -> int:
    counts = merge_stores(args.dest, args.sources, wait=args.wait)
    print(
        f"merged into {args.dest}: {counts.jobs} job(s), {counts.bounds} bound file(s), "
        f"{counts.scenarios} scenario fact(s), {counts.cached} cached policy or plan "
        f"file(s), {counts.tuned} tuned budget(s); {counts.kept} job(s) already there, "
        f"{counts.failed_skipped} failed job(s) not copied, {len(counts.refused)} refused"
    )
    for line in counts.refused:
        print(f"refused {line}", file=sys.stderr)
    return 1 if counts.refused else 0


def cmd_report(args) -> int:
    from .report.build import build_report  # lazy: the report package imports pandas

    written = build_report(args.results, pdf=args.pdf)
    print(
        f"report: {written['report']}\ntables: {written['tables']}\npage: {written['html']}\n"
        f"figures: {len(written['figures'])} file(s) in {Path(args.results) / 'figures'}"
    )
    if args.publish is not None:
        from .report.publish import publish  # lazy: the report package, only --publish

        copied = publish(args.results, args.publish, written["figures"])
        print(f"published: {len(copied)} file(s) in {args.publish}")
    return 0


# --------------------------------------------------------------------------- parser


def cmd_generate(args) -> int:
    """Write (or print) the instance of a family, seed and knobs."""
    knobs = _parse_config(args.knobs).items()
    raw = generator.generate(args.family, args.seed, {k.replace("-", "_"): v for k, v in knobs})
    text = generator.instance_text(raw)
    if args.out is None:
        sys.stdout.write(text)
        return 0
    if args.out.exists() and not args.force and args.out.read_bytes() != text.encode():
        raise ValueError(f"{args.out} exists with other content; --force replaces it")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out, text)
    print(
        f"wrote {args.out}: {raw['name']}, M = {raw['uavs']['count']}, K = "
        f"{sum(h['count'] for h in raw['users']['hotspots'])}, "
        f"R_min = {raw['system']['r_min_bps'] / 1e3:g} kbit/s"
    )
    return 0


def cmd_pool(args) -> int:
    """Write a pool of generated instances and its profile."""
    if not 1 <= args.size <= 10_000:
        raise ValueError(f"--size must be 1 to 10000, got {args.size}")
    if (args.out / "profile.yaml").exists():
        raise ValueError(f"{args.out} already holds a pool (profile.yaml); choose another --out")
    families = pool.FAMILY_CYCLE
    if args.families:
        families = tuple(f.strip() for f in args.families.split(",") if f.strip())
        unknown = [f for f in families if f not in generator.FAMILIES]
        if unknown or not families:
            raise ValueError(
                f"--families: unknown {', '.join(unknown) or '(none given)'}; families: "
                f"{', '.join(generator.FAMILIES)}"
            )
    counts = pool.write_pool(
        args.out, args.size, args.seed, lambda line: print(line, file=sys.stderr), families
    )
    print(
        f"wrote {counts['static']} static and {counts['dynamic']} dynamic instances under "
        f"{args.out}/instances ({counts['refused']} knob draws refused); run them with "
        f"`python -m uavbench run-all --profile {args.out}/profile.yaml`"
    )
    return 0


def cmd_hard_set(args) -> int:
    """Choose the hard set from pool stores (:mod:`uavbench.report.hardset`)."""
    from .report.hardset import write_hard_set  # lazy: the report package imports pandas

    if not 1 <= args.size <= 1000 or args.min_hard < 0:
        raise ValueError(f"--size must be 1 to 1000 and --min-hard >= 0, got {args.size}")
    for s in args.stores:
        if not (s / "runs").is_dir():
            raise ValueError(f"{s}: not a results store (no runs/ folder)")
    chosen = write_hard_set(
        args.stores, args.out, args.size, args.min_hard, lambda line: print(line, file=sys.stderr)
    )
    hard = sum(row["tier"] == "hard" for row in chosen)
    print(f"wrote {len(chosen)} instances ({hard} hard) with plans and cards under {args.out}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser, then one builder per command (:mod:`uavbench.cli_parser`)."""
    parser, sub = _p.top_level()
    _p.add_list(sub, cmd_list)
    _p.add_scenario(sub, cmd_scenario_show)
    _p.add_deploy(sub, cmd_deploy)
    _p.add_bound(sub, cmd_bound)
    _p.add_evaluate(sub, cmd_evaluate)
    _p.add_run(sub, cmd_run)
    _p.add_tune(sub, cmd_tune)
    _p.add_run_all(sub, cmd_run_all)
    _p.add_report(sub, cmd_report)
    _p.add_merge(sub, cmd_merge)
    _p.add_generate(sub, cmd_generate, generator.knob_table())
    _p.add_pool(sub, cmd_pool)
    _p.add_hard_set(sub, cmd_hard_set)
    return parser


SEED_OPTIONS = ("seed", "user_seed", "world_seed", "search_seed")
"""The integer seed flags: 0 to jobs.MAX_SEED, the range numpy and torch both take."""


def _check_seeds(args) -> None:
    """A seed flag out of range is a one-line error naming the flag (numpy's own message,
    'expected non-negative integer', named none)."""
    seeds = {name: getattr(args, name, None) for name in SEED_OPTIONS}
    if all(value is None for value in seeds.values()):
        return
    for name, value in seeds.items():
        if value is not None and not 0 <= value <= MAX_SEED:
            flag = "--" + name.replace("_", "-")
            raise ValueError(f"{flag} must be an integer from 0 to {SEED_LIMIT_TEXT}, got {value}")


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if threading.current_thread() is threading.main_thread():  # Ctrl+C / SIGINT stops a run
        signal.signal(signal.SIGINT, signal.default_int_handler)  # even started with it ignored
    try:
        _check_seeds(args)
        return args.func(args)
    except BrokenPipeError:  # stdout closed early (`... | head`): stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except USER_ERRORS as exc:
        if os.environ.get("UAVBENCH_DEBUG"):
            raise
        print(f"uavbench: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("uavbench: interrupted", file=sys.stderr)
        return 130
