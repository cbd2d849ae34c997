"""Cost growth with K (users), M (UAVs) and T (slots): evaluator, deployment, every method.

The problems are ``city-20k``'s geometry (10 km x 10 km, eight hotspots, five threats)
with the hotspot counts scaled to K, a fixed fleet M (``n_uavs``; no Algorithm 2 search)
and T slots. From the base point K = 1500, M = 8, T = 50 one dimension is swept at a
time: K in {400, 1500, 5000, 20 000, 100 000}, M in {4, 8, 16, 32, 64}, T in
{50, 100, 200}. Timed (one run each, wall seconds, one process):

* ``evaluate``: scoring the hover plan (T M K links);
* ``takm``: the TAKM deployment at the fixed M (the scenario's restarts);
* methods through ``ub.run_method`` at reduced budgets (``BUDGETS``), wall time minus
  the deployment (``wall_total_s``): hover, loiter, gpso, opso, nlp, sca, matd3, and the
  decompositions sca-blocks (``sca`` with ``block_uavs: 4``) and nlp-blocks (``nlp``
  with ``block_uavs: 2``, 20 IPOPT iterations per block).
  A method whose memory estimate refuses the problem (``check_memory``), whose run
  would exceed ``MAX_LINK_EVALS`` link evaluations, or (NLP, SCA) whose problem has
  more than ``MAX_SOLVER_LINKS`` links is skipped and listed.

The exponent of each curve is the slope of log(time) on log(size) (least squares,
points above 5 ms), beside the exponent the method's analytic complexity predicts
(``ANALYTIC``). Every method runs once on ``tiny`` first, so that imports and first-call
costs stay out of the timings, and the city's cached safe-grid tree is built. Writes a
Markdown table and ``--figure`` (default ``docs/scaling.png``).

    python benchmarks/bench_scaling.py [--quick] [--figure PATH]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import uavbench as ub
from uavbench.deploy import takm
from uavbench.methods import SettingsError, check_memory, make_problem
from uavbench.registry import get_method

BASE = {"K": 1500, "M": 8, "T": 50}
SWEEPS = {
    "K": [400, 1500, 5000, 20_000, 100_000],
    "M": [4, 8, 16, 32, 64],
    "T": [50, 100, 200],
}
QUICK_SWEEPS = {"K": [400, 1500, 5000, 20_000], "M": [4, 8, 16, 32], "T": [50, 100]}
BUDGETS = {
    "hover": {},
    "loiter": {},
    "gpso": {"n_particles": 4, "iterations": 2, "threads": 1},
    "opso": {"n_particles": 4, "iterations": 2, "threads": 1},
    "nlp": {"max_iter": 5, "outer_rounds": 1},
    "sca": {"max_iters": 1},
    "sca-blocks": {"max_iters": 1, "block_uavs": 4},
    "nlp-blocks": {"max_iter": 20, "block_iters": 1, "block_uavs": 2},
    "matd3": {
        "episodes": 1,
        "actor_hidden": [64, 64],
        "critic_hidden": [64, 64],
        "batch_size": 32,
        "learning_starts": 25,
        "progress": False,
    },
}
"""Reduced budgets: enough work per slot to show the growth, small enough to sweep."""
METHOD = {"sca-blocks": "sca", "nlp-blocks": "nlp"}
"""The registered method of a label that is not a method name."""
MAX_LINK_EVALS = 3e9
"""Runs beyond this many link evaluations (budget x T x M x K) are skipped here."""
MAX_SOLVER_LINKS = 2.5e6
"""The whole-horizon NLP and SCA are skipped above this many T x M x K links (their
build and solve grow faster than the links: 319 s for the NLP at K = 20 000, M = 8,
T = 50 in a run of 2026-12-17)."""
LINK_EVALS_PER_SLOT = {
    "gpso": 8,
    "opso": 8,
    "nlp": 20,
    "sca": 10,
    "sca-blocks": 10,
    "nlp-blocks": 20,
    "matd3": 2,
}
"""Approximate link evaluations per (slot, UAV, user) of one run at ``BUDGETS``."""
ANALYTIC = {
    "evaluate": {"K": 1, "M": 1, "T": 1},
    "takm": {"K": 1, "M": 1, "T": 0},
    "hover": {"K": 1, "M": 1, "T": 1},
    "loiter": {"K": 1, "M": 1, "T": 1},
    "gpso": {"K": 1, "M": 1, "T": 1},
    "opso": {"K": 1, "M": 1, "T": 1},
    "nlp": {"K": 1, "M": 1, "T": 1},
    "sca": {"K": 1, "M": 1, "T": 1},
    "sca-blocks": {"K": 1, "M": 1, "T": 1},
    "nlp-blocks": {"K": 1, "M": 1, "T": 1},
    "matd3": {"K": 1, "M": 1, "T": 1},
}
"""Exponents of the paper's formulas in each size at a fixed budget (k-means iterations
and IPOPT / SCA iterations held fixed; PSO's M^2 and MN terms are small next to MK).
The NLP's per-iteration linear algebra can exceed 1 in T and M (sparse KKT
factorisations)."""


def problem_scenario(k: int, m: int, t: int):
    """``city-20k`` with its hotspot, trapped and uniform counts scaled to K users, T slots
    and the fixed fleet M."""
    base = ub.load_scenario("city-20k")
    users = base.config["users"]
    scale = k / base.n_users
    counts = [round(h["count"] * scale) for h in users["hotspots"]]
    trapped = round(users["trapped"]["count"] * scale)
    uniform = k - sum(counts) - trapped
    overrides = {
        "users": {
            "hotspots": [{**h, "count": c} for h, c in zip(users["hotspots"], counts, strict=True)],
            "trapped": {"count": trapped},
            "uniform": {"count": uniform},
        },
        "uavs": {"count": m},
        "episode": {"slots": t},
    }
    return ub.load_scenario("city-20k", overrides=overrides)


def time_point(k: int, m: int, t: int, methods: list[str], skipped: list[str]) -> dict:
    """Wall seconds of every timed item at (K, M, T)."""
    sc = problem_scenario(k, m, t)
    out = {}
    t0 = time.perf_counter()
    takm(sc, m, seed=0)
    out["takm"] = time.perf_counter() - t0
    problem = make_problem(sc)
    hover = ub.Plan(
        np.broadcast_to(problem.start, (t + 1, m, 2)).copy(), np.full((t, m), sc.params.p_max_w)
    )
    t0 = time.perf_counter()
    ub.evaluate(sc, hover)
    out["evaluate"] = time.perf_counter() - t0
    for name in methods:
        links = LINK_EVALS_PER_SLOT.get(name, 1) * t * m * k
        method, budget = METHOD.get(name, name), BUDGETS[name]
        try:
            check_memory(
                get_method(method), problem.dims, settings=get_method(method).resolve_budget(budget)
            )
        except SettingsError:
            skipped.append(f"{name} at K={k}, M={m}, T={t}: memory estimate refuses it")
            continue
        if name in ("nlp", "sca") and t * m * k > MAX_SOLVER_LINKS:
            skipped.append(f"{name} at K={k}, M={m}, T={t}: T x M x K above {MAX_SOLVER_LINKS:.1e}")
            continue
        if links > MAX_LINK_EVALS:
            skipped.append(f"{name} at K={k}, M={m}, T={t}: ~{links:.1e} link evaluations")
            continue
        res = ub.run_method(method, sc, seed=0, budget=budget)
        out[name] = res.stats["wall_total_s"]
    return out


def exponent(sizes, times) -> float:
    """Least-squares slope of log(time) on log(size) over points above 5 ms."""
    pts = [(s, x) for s, x in zip(sizes, times, strict=True) if x is not None and x > 5e-3]
    if len(pts) < 2:
        return float("nan")
    s, x = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    return float(np.polyfit(s, x, 1)[0])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a smaller grid (no K = 1e5, M = 64)")
    ap.add_argument("--figure", type=Path, default=Path("docs/scaling.png"))
    ap.add_argument("--methods", default=",".join(BUDGETS), help="comma-separated methods")
    args = ap.parse_args()
    methods = args.methods.split(",")
    sweeps = QUICK_SWEEPS if args.quick else SWEEPS
    items = ["evaluate", "takm", *methods]
    tiny = ub.load_scenario("tiny")
    for name in methods:  # imports, JIT set-up and first-call costs stay out of the timings
        ub.run_method(METHOD.get(name, name), tiny, seed=0, budget=BUDGETS[name])
    takm(problem_scenario(400, 4, 50), 4, seed=0)  # builds the cached safe-grid tree
    results: dict[str, dict[str, list]] = {}
    skipped: list[str] = []
    for dim, values in sweeps.items():
        results[dim] = {name: [] for name in items}
        for v in values:
            point = {**BASE, dim: v}
            timed = time_point(point["K"], point["M"], point["T"], methods, skipped)
            for name in items:
                results[dim][name].append(timed.get(name))
            print(f"{dim} = {v}: " + ", ".join(f"{n} {x:.3g} s" for n, x in timed.items()))
    print()
    print("| item | " + " | ".join(f"exponent in {d} (analytic)" for d in sweeps) + " |")
    print("|---|" + "---|" * len(sweeps))
    for name in items:
        cells = [
            f"{exponent(sweeps[d], results[d][name]):.2f} ({ANALYTIC[name][d]})" for d in sweeps
        ]
        print(f"| {name} | " + " | ".join(cells) + " |")
    print()
    print("| item | " + " | ".join(f"{d} = {v}" for d in sweeps for v in sweeps[d]) + " |")
    print("|---|" + "---|" * sum(len(v) for v in sweeps.values()))
    for name in items:
        cells = ["-" if x is None else f"{x:.3g}" for d in sweeps for x in results[d][name]]
        print(f"| {name} (s) | " + " | ".join(cells) + " |")
    if skipped:
        print("\nskipped: " + "; ".join(skipped))
    _figure(sweeps, results, args.figure)
    print(f"\nfigure: {args.figure}")


def _figure(sweeps, results, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(sweeps), figsize=(4.2 * len(sweeps), 3.8))
    for ax, (dim, values) in zip(axes, sweeps.items(), strict=True):
        for name, times in results[dim].items():
            pts = [(v, x) for v, x in zip(values, times, strict=True) if x is not None]
            if pts:
                ax.plot(*zip(*pts, strict=True), marker="o", lw=1.2, label=name)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(dim)
        ax.set_title(
            f"wall time vs {dim} ({', '.join(f'{k}={v}' for k, v in BASE.items() if k != dim)})",
            fontsize=8,
        )
    axes[0].set_ylabel("wall time (s)")
    axes[-1].legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)


if __name__ == "__main__":
    main()
