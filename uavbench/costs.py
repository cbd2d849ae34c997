"""What a profile costs (``run-all --dry-run``, docs/usage.md): per experiment and method
label, the jobs left and their core-hours, from the store's measured job times where a
group has finished runs, else from the documented per-job estimates below; and the
estimates :mod:`uavbench.shards` balances its shards with.

:data:`ESTIMATES_S` are core-seconds per job at the ``paper`` scenario's size (K = 300
users, T = 100 slots, M = 4 UAVs), measured on this project's 2-core machine: a
paper-budget MATD3 training 855, MADDPG 1195, ``matd3-strong`` 315, a GPSO or OPSO
episode about 160 with the exact kernel (``baselines/pso_kernel.py``; 520 before it), the
NLP 176, the SCA 17; a quick-budget job about 2 (the quick profile's
261 jobs in 260 s on 2 workers). They ignore the problem's size and the policy and plan
caches only as far as :func:`job_estimates` counts a job that shares another's policy or
solve as a quick one, so they are a guide for planning and for balancing shards, not a
measurement.
"""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

import numpy as np

from . import store
from .freshness import finished_or_why
from .jobs import Job, resolved_controller

ESTIMATES_S = {
    ("matd3", "paper"): 855.0,
    ("maddpg", "paper"): 1195.0,
    ("matd3-strong", "paper"): 315.0,
    ("gpso", "paper"): 160.0,
    ("opso", "paper"): 160.0,
    ("nlp", "paper"): 176.0,
    ("sca", "paper"): 17.0,
    ("hover", "paper"): 1.0,
    ("loiter", "paper"): 1.0,
}
"""(method, budget) -> core-seconds per job at the paper's size (module doc); ``tuned``
and ``handtuned`` count as ``paper`` (the tuning itself is not counted)."""
QUICK_JOB_S = 2.0
"""A quick-budget job, core-seconds."""
OTHER_JOB_S = 60.0
"""A paper-budget job of a method without a measured estimate, core-seconds."""


SCALES = {
    "gpso": {"n_particles": 250, "iterations": 400},
    "opso": {"n_particles": 250, "iterations": 400},
    "matd3": {"episodes": 400},
    "maddpg": {"episodes": 400},
    "matd3-strong": {"episodes": 400},
}
"""Settings a job's cost is proportional to, at their paper values: a profile's
``config`` that changes them scales the estimate (a PSO's evaluations, a learner's
episodes)."""


def estimate_job_s(job: Job) -> float:
    """The documented estimate of one job, core-seconds (module doc), scaled by the
    job's :data:`SCALES` settings."""
    if job.budget == "quick":
        return QUICK_JOB_S
    scale = 1.0
    for name, paper in SCALES.get(job.method, {}).items():
        value = job.config.get(name, paper)
        if isinstance(value, (int, float)) and not isinstance(value, bool) and value > 0:
            scale *= value / paper
    return ESTIMATES_S.get((job.method, "paper"), OTHER_JOB_S) * scale


def shard_group(job: Job) -> str:
    """The jobs that share work and so a store (:mod:`uavbench.shards`), as a canonical
    string: one method, budget, setting (a learner's ``train_scenario`` aside) and seed on
    one problem's calm world (scenario, user layout and fleet; the ``train_scenario``
    instead where one is set, whatever the fleet), whose jobs share one trained policy or
    one offline solve over every experiment and disturbance level; a tuned method's jobs
    in one experiment (its tuning)."""
    if job.budget == "tuned":
        return json.dumps(["tuned", job.experiment, job.method])
    config = {k: v for k, v in job.config.items() if k != "train_scenario"}
    train = job.config.get("train_scenario")
    own = [job.scenario] + ([job.user_seed, job.n_uavs] if job.user_seed or job.n_uavs else [])
    world = [train] if train is not None else own
    return json.dumps([job.method, job.budget, config, job.seed, world], sort_keys=True)


def job_estimates(jobs: list[Job], done: set[str] = frozenset()) -> list[float]:
    """Each job's documented estimate, core-seconds: :func:`estimate_job_s` for the first
    job of its :func:`shard_group` (in profile order) and :data:`QUICK_JOB_S` for the
    rest, which load its policy or solve (a re-planning solver in closed loop shares
    nothing: its full estimate); a group with a job in ``done`` (shard groups) has that
    work done already."""
    seen = set(done)
    out = []
    for job in jobs:
        group = shared_work_group(job)
        if group is None:
            out.append(estimate_job_s(job))  # a re-planning solver shares nothing
            continue
        out.append(QUICK_JOB_S if group in seen else estimate_job_s(job))
        seen.add(group)
    return out


def shared_work_group(job: Job) -> str | None:
    """The :func:`shard_group` of a job that shares its work (a trained policy, an offline
    solve) with the other jobs of that group; None for a re-planning solver in closed
    loop, which shares nothing. The runner never runs two jobs of one group at once
    (:class:`uavbench.executors.GroupQueue`)."""
    if job.controller is not None and resolved_controller(job) == "replan":
        if job.method not in SCALES or "episodes" not in SCALES[job.method]:
            return None
    return shard_group(job)


def progress_rows(jobs: list[Job], root: str | Path) -> list[dict]:
    """What a run-all on ``root`` has left, per experiment and method label (``--dry-run``):
    jobs, finished (ok, verified and not stale, as :func:`finished_or_why` decides), left,
    the measured job wall time of the finished ones (mean, s; None when none has
    finished), and the time left, s: the measured mean times the jobs left, or without one
    the documented estimates (``source``). Reads the store only: nothing runs and nothing
    is written."""
    root = Path(root)
    groups: dict[tuple[str, str], dict] = {}
    hashes: dict = {}
    left_jobs: dict[tuple[str, str], list[Job]] = defaultdict(list)
    done_groups: set[str] = set()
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
            done_groups.add(shard_group(job))
        else:
            left_jobs[(job.experiment, job.label)].append(job)
    left = [j for group in left_jobs.values() for j in group]
    estimates = dict(zip(map(id, left), job_estimates(left, done_groups), strict=True))
    rows = []
    for group, row in groups.items():
        walls = [w for w in row.pop("_walls") if w is not None]
        mean = float(np.mean(walls)) if walls else None
        left = row["jobs"] - row["finished"]
        estimate = sum(estimates[id(j)] for j in left_jobs[group])
        rows.append(
            {
                **row,
                "left": left,
                "mean_job_s": mean,
                "left_est_s": estimate if mean is None else left * mean,
                "source": "estimate" if mean is None else "measured",
            }
        )
    return rows


def _hours(seconds: float) -> str:
    return f"{seconds / 3600:.1f} h"


def progress_text(rows: list[dict], n_workers: int) -> str:
    """``--dry-run``'s table, its core-hours per experiment and the totals."""
    head = f"{'experiment':16s} {'method':22s} {'jobs':>5s} {'done':>5s} {'left':>5s}"
    lines = [head + f" {'mean job':>10s} {'left (core-h)':>14s}"]
    for r in rows:
        mean = "-" if r["mean_job_s"] is None else f"{r['mean_job_s']:.1f} s"
        est = f"{r['left_est_s'] / 3600:.2f}" + (" est." if r["source"] == "estimate" else "")
        lines.append(
            f"{r['experiment']:16s} {r['method']:22s} {r['jobs']:5d} {r['finished']:5d} "
            f"{r['left']:5d} {mean:>10s} {est:>14s}"
        )
    per_experiment: dict[str, float] = defaultdict(float)
    for r in rows:
        per_experiment[r["experiment"]] += r["left_est_s"]
    lines.append(
        "left per experiment (core-h): "
        + ", ".join(f"{e} {s / 3600:.2f}" for e, s in per_experiment.items())
    )
    total = sum(r["jobs"] for r in rows)
    done = sum(r["finished"] for r in rows)
    if done == total:
        lines.append(f"{total} job(s): all finished, nothing left to run.")
        return "\n".join(lines)
    left_s = sum(per_experiment.values())
    estimated = sum(r["left"] for r in rows if r["source"] == "estimate")
    lines.append(
        f"{total} job(s): {done} finished, {total - done} left, about {_hours(left_s)} of job "
        f"time ({_hours(left_s / n_workers)} on {n_workers} worker(s)); {estimated} of them "
        "from the documented estimates (est., uavbench/costs.py), the rest from this store's "
        "measured times. Bound tasks and tuning are not counted."
    )
    return "\n".join(lines)
