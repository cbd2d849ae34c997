"""One block's solve of the decomposed SCA and NLP on ``city-20k`` (M = 129, from hover),
by block size: what ``block_uavs`` costs per UAV.

For each size n in ``--sizes`` the first block (UAVs 0 .. n-1) is built from the hover
plan's iterate and solved once, in process: wall seconds, the solver's own seconds,
IPOPT's iteration count (NLP), and the block's predicted gain (bit/J). Prints a
Markdown table.

    python benchmarks/bench_blocks.py [--sizes 1,2,4,8] [--methods sca,nlp]
"""

from __future__ import annotations

import argparse
import time

import uavbench as ub
from uavbench.baselines import nlp_blocks, sca_blocks
from uavbench.baselines.heuristics import hover_plan
from uavbench.baselines.sca import Fleet, Iterate, fixed_association_ee
from uavbench.registry import get_method

RHO_M = 20.0
"""Trust region of the timed solve, m (both methods' default)."""
DECOMPOSITIONS = {"sca": sca_blocks.SCA_BLOCKS, "nlp": nlp_blocks.NLP_BLOCKS}


def time_block(method: str, fleet: Fleet, cur: Iterate, n: int) -> dict:
    """Build and solve block 0 of size n; its timings and gain."""
    dec = DECOMPOSITIONS[method]
    settings = get_method(method).resolve_budget("paper", {"block_uavs": n})
    blocks = sca_blocks.block_ranges(fleet.M, n)[:1]
    values, unit = dec.values(fleet, cur, RHO_M, settings, blocks)[0]
    t0 = time.perf_counter()
    state = dec.build(dec.specs(fleet, blocks, settings)[0])
    out = dec.solve(state, values)
    wall = time.perf_counter() - t0
    return {
        "wall_s": wall,
        "per_uav_s": wall / n,
        "solver_s": out.get("solver_s"),
        "status": out["status"],
        "ipopt_iterations": out.get("ipopt_iterations", "-"),
        "gain": out.get("value", float("nan")) / unit,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="1,2,4,8", help="comma-separated block sizes")
    ap.add_argument("--methods", default="sca,nlp", help="comma-separated: sca, nlp")
    args = ap.parse_args()
    problem = ub.make_problem(ub.load_scenario("city-20k"), n_uavs=129)
    fleet = Fleet.from_problem(problem)
    hover = hover_plan(problem)
    ee = fixed_association_ee(fleet, hover.positions, hover.tx_power_w)[0]
    cur = Iterate(hover.positions.copy(), hover.tx_power_w.copy(), ee)
    print(
        "| method | UAVs per block | wall (s) | per UAV (s) | solver (s) | status "
        "| IPOPT iterations | predicted gain (bit/J) |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for method in args.methods.split(","):
        for n in (int(s) for s in args.sizes.split(",")):
            r = time_block(method, fleet, cur, n)
            solver = "-" if r["solver_s"] is None else f"{r['solver_s']:.3g}"
            print(
                f"| {method} | {n} | {r['wall_s']:.3g} | {r['per_uav_s']:.3g} | {solver} "
                f"| {r['status']} | {r['ipopt_iterations']} | {r['gain']:.4g} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
