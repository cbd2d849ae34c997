"""Shards of a profile (``run-all --shard k/n``, docs/usage.md): n machines each run one
part of a profile's jobs and bound tasks, and ``merge`` joins their stores into what one
run-all gives.

The split is deterministic (the same profile and filters give the same shards, on any
machine) and keeps together what must run in one store:

* the jobs of one *group* (:func:`uavbench.costs.shard_group`): one method with one
  budget and one setting, one seed, on one problem's calm world (its scenario, user layout
  and fleet; a learner's ``train_scenario`` instead). A learner's jobs there share one trained
  policy (its cache), an offline method's share one offline solve (the plan cache), over
  every disturbance level and experiment; the jobs of a method with ``budget: tuned`` in
  one experiment share its tuning, so they are one group too;
* each bound task goes to the shard that runs the first job (in profile order) of its
  problem, so every bound is computed once and beside a job that needs it.

Groups are dealt longest first (:func:`uavbench.costs.job_estimates`, documented
estimates, never the store's timings, which differ between machines) to the shard with
the least work so far, ties to the lower shard.
"""

from __future__ import annotations

import re

from .costs import job_estimates, shard_group
from .jobs import Job
from .store import problem_key

SHARD_PATTERN = re.compile(r"^([1-9][0-9]*)/([1-9][0-9]*)$")


def parse_shard(text: str) -> tuple[int, int]:
    """``"k/n"`` -> (k, n) with 1 <= k <= n; a ValueError naming the problem otherwise."""
    match = SHARD_PATTERN.match(str(text).strip())
    if match is None:
        raise ValueError(f"--shard must be k/n with integers 1 <= k <= n, got {text!r}")
    k, n = int(match[1]), int(match[2])
    if k > n:
        raise ValueError(f"--shard {text}: k must be at most n = {n}")
    return k, n


def assign_groups(jobs: list[Job], n_shards: int) -> dict[str, int]:
    """Group -> shard (1..n): longest group first to the least-loaded shard (module doc)."""
    cost: dict[str, float] = {}
    for job, estimate in zip(jobs, job_estimates(jobs), strict=True):
        group = shard_group(job)
        cost[group] = cost.get(group, 0.0) + estimate
    load = [0.0] * n_shards
    out = {}
    for group in sorted(cost, key=lambda g: (-cost[g], g)):
        shard = min(range(n_shards), key=lambda i: (load[i], i))
        out[group] = shard + 1
        load[shard] += cost[group]
    return out


def select_shard(jobs: list[Job], k: int, n_shards: int) -> tuple[list[Job], set[str]]:
    """Shard ``k`` of ``n_shards``: its jobs (in profile order) and the problem keys whose
    bound tasks it computes (those whose first job is its own)."""
    shard_of = assign_groups(jobs, n_shards)
    mine = [j for j in jobs if shard_of[shard_group(j)] == k]
    first: dict[str, int] = {}
    for job in jobs:
        first.setdefault(problem_key(job.__dict__), shard_of[shard_group(job)])
    return mine, {key for key, shard in first.items() if shard == k}
