"""Speed of GPSO / OPSO (baselines/pso.py): is the paper budget affordable?

The paper budget is 100 slots x 250 particles x 400 iterations = 10^7 particle
evaluations per episode (1.6 * 10^10 links on `paper`, M = 4, K = 400). This
script measures, on one scenario, the two objective kernels side by side (``full``:
the evaluator's ``score_slots`` on every link; ``fast``: the exact kernel of
baselines/pso_kernel.py, the channel only where the association can change):

* the objective's throughput in particle evaluations per second: one unsplit
  ``slot_metrics`` call per swarm (with input checks, the plain way), one unsplit
  ``score_slots`` call, one unsplit ``swarm_rewards`` call (the fast kernel), and
  :class:`baselines.pso.SlotObjective` with each kernel on 1 and ``--threads``
  threads (the swarm split into cache-sized parts / halves); every case is checked
  to give the same rewards bit for bit;
* one slot at the given budget (default the paper's 250 x 400) with each kernel: wall
  time and the share spent in pyswarms itself (swarm update, bookkeeping) versus the
  objective, and whether both kernels found the same best decision; the episode time
  is estimated as T times that slot;
* with ``--episode``, the whole episode through ``ub.run_method`` with the default
  (fast) kernel (minutes on 2 cores; the machine may be shared, so run it
  deliberately), scored against ``hover``.

    nice python benchmarks/bench_pso.py [--episode] [--method gpso] [--threads 2]
"""

from __future__ import annotations

import argparse
import dataclasses
import functools

import numpy as np
from timing import best_time

import uavbench as ub
from uavbench.baselines.pso import (
    BUDGETS,
    KERNELS,
    SlotObjective,
    _global_best_pso,
    initial_swarm,
    optimise_slot,
    seeded_global_numpy,
)
from uavbench.baselines.pso_kernel import swarm_rewards
from uavbench.evaluator import score_slots
from uavbench.registry import get_method


def print_table(rows: list[tuple[str, str, str]]) -> None:
    """Rows of (quantity, value, note) as an aligned plain-text table."""
    width = max(len(r[0]) for r in rows)
    vwidth = max(len(r[1]) for r in rows)
    print(f"{'quantity':{width}s}  {'value':>{vwidth}s}  note")
    print(f"{'-' * width}  {'-' * vwidth}  ----")
    for name, value, note in rows:
        print(f"{name:{width}s}  {value:>{vwidth}s}  {note}")


def objective_rows(sc, problem, optimise_power, n_particles, threads, calls) -> list:
    rng = np.random.default_rng(0)
    m, k = problem.n_uavs, sc.n_users
    x = rng.uniform(size=(n_particles, (3 if optimise_power else 2) * m))
    prev = problem.start
    with SlotObjective(sc, m, optimise_power) as one:
        pos, power = one.decode(x, prev)
    prev_b = np.broadcast_to(prev, pos.shape)
    cases = [
        ("slot_metrics, whole swarm", lambda: ub.slot_metrics(sc, pos, prev_b, power).reward),
        ("score_slots, whole swarm", lambda: score_slots(sc, pos, prev_b, power).reward),
        ("swarm_rewards (fast), whole swarm", lambda: swarm_rewards(sc, pos, prev_b, power)),
    ]
    objectives = [
        (f"SlotObjective {kernel}, {n} thread(s)", SlotObjective(sc, m, optimise_power, n, kernel))
        for n in sorted({1, threads})
        for kernel in KERNELS[::-1]  # full (the evaluator) first
    ]
    cases += [(name, functools.partial(lambda o: -o(x, prev), obj)) for name, obj in objectives]
    rows, reference, seconds = [], None, {}
    for name, fn in cases:
        reward = fn()
        reference = reward if reference is None else reference
        if not np.array_equal(reward, reference):
            raise RuntimeError(f"{name}: the rewards differ from slot_metrics'")
        dt = seconds[name] = best_time(fn, calls)
        rows.append(
            (
                f"objective: {name}",
                f"{n_particles / dt:,.0f}",
                f"particle-evals/s ({n_particles * m * k / dt:.3g} links/s)",
            )
        )
    for _, obj in objectives:
        obj.__exit__(None, None, None)
    for n in sorted({1, threads}):
        full, fast = (seconds[f"SlotObjective {kernel}, {n} thread(s)"] for kernel in KERNELS[::-1])
        rows.append((f"objective speed-up, {n} thread(s)", f"{full / fast:.2f}", "x (full / fast)"))
    return rows


def slot_rows(sc, problem, optimise_power, settings, seed) -> list:
    m, t_slots = problem.n_uavs, sc.params.n_slots
    n, iters = settings.n_particles, settings.iterations
    _global_best_pso()  # import pyswarms before timing
    rows, results = [], {}
    for kernel in KERNELS[::-1]:  # full first: the old path
        rng = np.random.default_rng(seed)
        with (
            SlotObjective(sc, m, optimise_power, settings.threads, kernel) as objective,
            seeded_global_numpy(np.random.SeedSequence(seed)),
        ):
            init = initial_swarm(rng, n, m, optimise_power, None)
            res = results[kernel] = optimise_slot(objective, problem.start, init, settings)
        pyswarms_s = res.wall_s - res.objective_s
        rows += [
            (f"one slot {n} x {iters}, {kernel}: wall", f"{res.wall_s:.2f}", "s"),
            (
                f"one slot, {kernel}: in the objective",
                f"{res.objective_s:.2f}",
                f"s ({n * iters / res.objective_s:,.0f} particle-evals/s)",
            ),
            (
                f"one slot, {kernel}: in pyswarms itself",
                f"{pyswarms_s:.3f}",
                f"s ({100 * pyswarms_s / res.wall_s:.1f} % of the slot)",
            ),
            (f"one slot, {kernel}: best reward (eq. 22)", f"{res.reward:.4f}", ""),
            (
                f"episode estimate, {kernel} ({t_slots} slots)",
                f"{t_slots * res.wall_s / 60:.1f}",
                f"min ({settings.threads} thread(s))",
            ),
        ]
    full, fast = results["full"], results["fast"]
    same = np.array_equal(full.decision, fast.decision) and full.reward == fast.reward
    rows += [
        ("one slot: speed-up", f"{full.wall_s / fast.wall_s:.2f}", "x wall (full / fast)"),
        ("one slot: same best decision", "yes" if same else "NO", "bit for bit"),
    ]
    return rows


def episode_rows(sc, method, settings, seed) -> list:
    res = ub.run_method(method, sc, seed=seed, budget=dataclasses.asdict(settings))
    hover = ub.run_method("hover", sc, seed=seed)
    s, mt = res.stats, res.metrics
    return [
        (
            f"episode {method}: wall",
            f"{s['wall_online_s'] / 60:.2f}",
            f"min ({s['online_per_slot_s']:.2f} s per slot)",
        ),
        ("episode: pyswarms share", f"{100 * s['pyswarms_share']:.1f}", "% of swarm time"),
        (
            "episode: objective evals",
            f"{s['objective_evals']:,}",
            f"({s['op_counts']['link_evals']:.3g} links)",
        ),
        ("episode: mean reward", f"{mt.mean_reward:.4f}", f"hover {hover.metrics.mean_reward:.4f}"),
        ("episode: EE", f"{mt.ee:.4g}", f"bit/J, hover {hover.metrics.ee:.4g}"),
        ("episode: coverage", f"{mt.coverage:.4f}", f"hover {hover.metrics.coverage:.4f}"),
        ("episode: safety-violation slots", f"{mt.safety_violation_slots}", ""),
        ("episode: dynamics violations", f"{mt.dynamics_violations}", "must be 0"),
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenario", default="paper")
    parser.add_argument("--method", choices=["opso", "gpso"], default="opso")
    parser.add_argument(
        "--budget",
        choices=sorted(BUDGETS),
        default="paper",
        help="budget of the slot and episode runs (default: paper)",
    )
    parser.add_argument(
        "--threads", type=int, default=None, help="objective threads (default: the budget's)"
    )
    parser.add_argument(
        "--calls", type=int, default=20, help="repeats of the throughput measurement (best of)"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--episode", action="store_true", help="also run the whole episode at the budget (minutes)"
    )
    args = parser.parse_args()

    sc = ub.load_scenario(args.scenario)
    problem = ub.make_problem(sc)
    threads = {} if args.threads is None else {"threads": args.threads}
    settings = get_method(args.method).resolve_budget(args.budget, threads)
    power = args.method == "opso"
    print(
        f"{args.method} on {sc.name}: M = {problem.n_uavs}, K = {sc.n_users}, "
        f"T = {sc.params.n_slots}; budget {args.budget}: {settings.n_particles} particles "
        f"x {settings.iterations} iterations, {settings.threads} thread(s); "
        f"numpy {np.__version__}\n"
    )
    rows = objective_rows(sc, problem, power, settings.n_particles, settings.threads, args.calls)
    rows += slot_rows(sc, problem, power, settings, args.seed)
    if args.episode:
        rows += episode_rows(sc, args.method, settings, args.seed)
    print_table(rows)


if __name__ == "__main__":
    main()
