"""Jobs that share work never run at once (uavbench/executors.py GroupQueue, the runner's
HOOKS.group): a learner's jobs that share one trained policy, or an offline method's that
share one solve, wait for the first one instead of training or solving beside it."""

from __future__ import annotations

from uavbench.executors import GroupQueue
from uavbench.jobs import expand_jobs, load_profile
from uavbench.runner import HOOKS, BoundTask


def test_a_task_waits_while_its_group_runs_and_the_order_is_kept():
    groups = {"a1": "a", "a2": "a", "b1": "b", "n1": None, "n2": None, "a3": "a"}
    queue = GroupQueue(list(groups), groups.get)
    assert [queue.take(), queue.take(), queue.take(), queue.take()] == ["a1", "b1", "n1", "n2"]
    assert queue.take() is None and queue.todo == ["a2", "a3"]  # both wait for a1
    queue.release("b1")
    assert queue.take() is None  # b's end frees no a
    queue.release("a1")
    assert queue.take() == "a2" and queue.take() is None
    queue.release("a2")
    assert queue.take() == "a3" and queue.todo == []


def test_jobs_that_share_a_policy_or_a_solve_are_one_group(tmp_path):
    """In the standard profile, main's maddpg-takm on paper and unseen-users' (trained on
    paper) share seed s's policy; the replayed loiter's levels share one offline solve; a
    re-planning SCA shares nothing, and a bound task has no group."""
    jobs, _ = expand_jobs(load_profile("standard"))
    by = {(j.experiment, j.label, j.scenario_label, j.seed): j for j in jobs}
    group = HOOKS.group
    main = group(by["main", "maddpg-takm", "paper", 0])
    assert main is not None
    assert group(by["unseen-users", "maddpg-takm", "paper-u4", 0]) == main
    assert group(by["unseen-users", "maddpg-takm", "paper-u4", 1]) != main  # another seed
    replays = {group(j) for j in jobs if j.label == "loiter-replay" and j.seed == 0}
    assert len(replays) == 1 and None not in replays
    assert {group(j) for j in jobs if j.label == "sca-mpc"} == {None}
    task = BoundTask({}, "paper", "k", {}, None)
    assert group(task) is None
