"""Benchmark of the SCA baseline: compile time, time per iteration, convergence, EE per iteration.

    nice python benchmarks/bench_sca.py                      # paper scenario, paper budget
    python benchmarks/bench_sca.py --scenario tiny --budget quick --max-iters 10

Runs ``ub.run_method("sca", ...)`` once and prints, from its stats: the subproblem size,
cvxpy build and DPP compile time (first solve), wall and Clarabel time per iteration, the
iteration at which it stopped and why, and per iteration the surrogate EE, the exact EE
under the fixed association and the evaluator's EE against the loiter warm start.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time

import numpy as np

import uavbench as ub


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper", help="scenario name or YAML path")
    ap.add_argument("--budget", default="paper", choices=["quick", "paper"])
    ap.add_argument("--max-iters", type=int, default=None, help="override the budget's max_iters")
    ap.add_argument("--trust-region-m", type=float, default=None, help="override rho, m")
    ap.add_argument("--rate-constraints", default=None, choices=["hard", "keep", "off"])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", default=None, help="also write the stats to this JSON file")
    args = ap.parse_args()

    from uavbench.baselines import sca  # cvxpy is imported here, not at uavbench import time

    sc = ub.load_scenario(args.scenario)
    overrides = {
        key: val
        for key, val in (
            ("max_iters", args.max_iters),
            ("trust_region_m", args.trust_region_m),
            ("rate_constraints", args.rate_constraints),
        )
        if val is not None
    }
    settings = sca.SCA.resolve_budget(args.budget, overrides)
    budget = dataclasses.asdict(settings)
    problem = ub.make_problem(sc)
    size = sca.PositionSubproblem(
        sca.Fleet.from_problem(problem), settings.rate_constraints
    ).problem.size_metrics
    t0 = time.perf_counter()
    res = ub.run_method("sca", sc, seed=args.seed, budget=budget)
    total = time.perf_counter() - t0
    st, hist = res.stats, res.stats["sca"]
    p = sc.params

    print(
        f"scenario {sc.name}: M = {st['n_uavs']}, K = {sc.users.shape[0]}, T = {p.n_slots} "
        f"({st['n_uavs'] * p.n_slots} UAV-slots, {sc.users.shape[0] * p.n_slots} user-slots)"
    )
    print(f"budget {args.budget}: {json.dumps(budget)}")
    print(
        f"subproblem: {size.num_scalar_variables} scalar variables, "
        f"{size.num_scalar_leq_constr} inequality rows, {size.num_scalar_eq_constr} equality "
        f"rows, hull vertices per UAV {st['hull_vertices']}, DPP {st['dpp']}"
    )
    solve = np.array(hist["solve_wall_s"])
    solver = np.array([s if s is not None else np.nan for s in hist["solver_s"]])
    print(
        f"build {st['build_s']:.2f} s | compile (first solve) {st['compile_s']:.2f} s | "
        f"first solve wall {solve[0]:.2f} s"
    )
    if len(solve) > 1:
        print(
            f"later solves: wall mean {solve[1:].mean():.3f} s, median "
            f"{np.median(solve[1:]):.3f} s; Clarabel mean {np.nanmean(solver[1:]):.3f} s"
        )
    per_iter = (st["wall_online_s"]) / max(st["iterations"], 1)
    print(
        f"iterations {st['iterations']} ({st['status']}), online time per iteration "
        f"{per_iter:.3f} s, run_method total {total:.1f} s"
    )
    print(
        f"surrogate non-decreasing {st['surrogate_monotone']}, ascent {st['surrogate_ascent']}, "
        f"warnings {len(st['warnings'])}"
    )
    print()
    warm = st["ee_warm_eval"]
    print(
        f"{'iter':>4} {'status':<18} {'solve s':>8} {'surrogate EE':>14} {'fixed EE':>14} "
        f"{'evaluator EE':>14} {'vs warm %':>10}"
    )
    print(
        f"{'warm':>4} {'loiter':<18} {'':>8} {'':>14} {st['ee_warm_fixed']:>14.1f} "
        f"{warm:>14.1f} {0.0:>10.4f}"
    )
    for i, status in enumerate(hist["status"]):
        sur, fix, ev = hist["surrogate_ee"][i], hist["ee_fixed"][i], hist["ee_eval"][i]
        fmt = lambda v: f"{v:>14.1f}" if v is not None else f"{'-':>14}"  # noqa: E731
        gain = f"{100 * (ev / warm - 1):>10.4f}" if ev is not None else f"{'-':>10}"
        print(f"{i:>4} {status[:18]:<18} {solve[i]:>8.3f} {fmt(sur)} {fmt(fix)} {fmt(ev)} {gain}")
    m = res.metrics
    print()
    print(
        f"final: EE {m.ee:.1f} bit/J ({100 * (m.ee / warm - 1):+.4f} % vs loiter), coverage "
        f"{m.coverage:.4f}, rate violations {m.rate_violation_pct:.3f} %, safety slots "
        f"{m.safety_violation_slots}, dynamics violations {m.dynamics_violations}"
    )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"stats": st, "total_s": total, "ee": m.ee}, fh, indent=1, default=str)


if __name__ == "__main__":
    main()
