"""Benchmark of what decides whether a problem fits: memory per link and deployment time.

    python benchmarks/bench_scale_costs.py                 # everything below
    python benchmarks/bench_scale_costs.py --skip-memory   # deployment only

Prints
* per method with ``bytes_per_link > 0`` (the whole-horizon solvers), the peak-RSS growth
  of one quick run on ``paper`` over its T x M x K links, each in a fresh process, beside
  the ``MethodSpec.bytes_per_link`` that ``methods.check_memory`` assumes;
* TAKM (10 restarts) on 10^5 uniform users at M = 10, with R_min lowered so a fleet
  exists (the k-means cost per Algorithm 2 step);
* the time for Algorithm 2 to refuse 10^5 users at the paper's R_min with at most 20 UAVs
  (its lower bound ``ceil(K / max_users_per_uav)``);
* ``city-100k`` at Algorithm 2's M = 361: one TAKM clustering (its 2 restarts) with the
  bounded nearest-centroid step and with the plain k-d tree (the same clustering), and
  ``ub.deploy`` at that M; with ``--algorithm2`` also the whole Algorithm 2 search
  (minutes).

``--coverage-curve`` prints instead the worst user's rate (Algorithm 2's test) of the
TAKM clustering at every M from 112 to 132 on ``city-20k``: how far from monotone in M
it is, which is why every step of the search is a whole TAKM run.
"""

from __future__ import annotations

import argparse
import importlib
import os
import subprocess
import sys
import time

import numpy as np

import uavbench as ub
from uavbench.deploy import DeploymentError, clustering_rates_bps, min_fleet, takm
from uavbench.registry import get_method

UNIFORM_1E5 = {"hotspots": [], "trapped": {"count": 0}, "uniform": {"count": 100_000}}

RSS_PROBE = """
import resource, uavbench as ub
sc = ub.load_scenario("paper")
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
ub.run_method("{name}", sc, seed=0, budget="quick")
after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print((after - before) * 1024)
"""


def memory_per_link() -> None:
    sc = ub.load_scenario("paper")
    dims = ub.make_problem(sc).dims
    links = dims.n_slots * dims.n_uavs * dims.n_users
    print(f"peak RSS growth of one quick run on paper ({links} links), fresh process each")
    for name in ub.methods():
        spec = get_method(name)
        if spec.bytes_per_link <= 0:
            continue
        out = subprocess.run(
            [sys.executable, "-c", RSS_PROBE.format(name=name)],
            capture_output=True,
            text=True,
            check=True,
            env={**os.environ, "UAVBENCH_PROGRESS": "0"},
        )
        grown = int(out.stdout.strip().splitlines()[-1])
        print(
            f"  {name:4s}: {grown / 2**20:6.0f} MiB, {grown / links:6.0f} B per link "
            f"(bytes_per_link assumed: {spec.bytes_per_link:.0f})"
        )


def deployment() -> None:
    sc = ub.load_scenario(
        "paper", overrides={"users": UNIFORM_1E5, "system": {"r_min_bps": 2000.0}}
    )
    t0 = time.perf_counter()
    result = takm(sc, 10, seed=0)
    print(
        f"TAKM, K = 10^5 uniform users, M = 10, 10 restarts: {time.perf_counter() - t0:.1f} s "
        f"(best restart: {result.iterations} Lloyd iterations)"
    )
    sc = ub.load_scenario("paper", overrides={"users": UNIFORM_1E5})
    t0 = time.perf_counter()
    try:
        min_fleet(sc)
    except DeploymentError as exc:
        wall = time.perf_counter() - t0
        print(f"Algorithm 2 refuses K = 10^5 at R_min = 128 kbit/s in {wall:.2f} s:")
        print(f"  {exc}")


CITY_100K_M = 361
"""Algorithm 2's M on city-100k (docs/performance.md)."""


def city_deployment(algorithm2: bool) -> None:
    deploy_mod = importlib.import_module("uavbench.deploy")  # ub.deploy is the function
    sc = ub.load_scenario("city-100k")
    t0 = time.perf_counter()
    sc.safe_grid_tree()  # built once per scenario and cached
    print(f"city-100k: safe-grid tree {time.perf_counter() - t0:.1f} s")
    bounded = deploy_mod._assigner

    def plain(points, m):
        return lambda centroids: deploy_mod._nearest(points, centroids)

    results = {}
    for label, assigner in (("bounded", bounded), ("plain k-d tree", plain)):
        deploy_mod._assigner = assigner
        t0 = time.perf_counter()
        results[label] = takm(sc, CITY_100K_M, seed=0)
        wall = time.perf_counter() - t0
        print(f"city-100k TAKM at M = {CITY_100K_M} (2 restarts), {label}: {wall:.1f} s")
    deploy_mod._assigner = bounded
    same = np.array_equal(results["bounded"].labels, results["plain k-d tree"].labels)
    print(f"  the same clustering: {same}")
    t0 = time.perf_counter()
    ub.deploy(sc, n_uavs=CITY_100K_M)
    print(f"city-100k ub.deploy(n_uavs={CITY_100K_M}): {time.perf_counter() - t0:.1f} s")
    if algorithm2:
        t0 = time.perf_counter()
        dep = ub.deploy(sc)
        wall = time.perf_counter() - t0
        print(f"city-100k ub.deploy (Algorithm 2): M = {dep.n_uavs} in {wall:.1f} s")


def coverage_curve(fleet_sizes=range(112, 133)) -> None:
    sc = ub.load_scenario("city-20k")
    r_min = sc.params.r_min_bps
    print(f"city-20k: worst user rate of TAKM at M (R_min = {r_min / 1e3:g} kbit/s)")
    for m in fleet_sizes:
        t0 = time.perf_counter()
        worst = float(clustering_rates_bps(sc, takm(sc, m, seed=0)).min())
        wall = time.perf_counter() - t0
        verdict = "serves" if worst >= r_min else "fails"
        print(f"  M = {m:3d}: {worst / 1e3:7.1f} kbit/s  {verdict:6s} ({wall:.1f} s)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--skip-memory", action="store_true", help="deployment timings only")
    ap.add_argument(
        "--algorithm2", action="store_true", help="also time city-100k's whole Algorithm 2"
    )
    ap.add_argument(
        "--coverage-curve",
        action="store_true",
        help="only the worst user rate of TAKM at M = 112..132 on city-20k",
    )
    args = ap.parse_args()
    if args.coverage_curve:
        coverage_curve()
        return
    if not args.skip_memory:
        memory_per_link()
    deployment()
    city_deployment(args.algorithm2)


if __name__ == "__main__":
    main()
