"""Speed of the shared evaluator: link evaluations per second.

A link is one (slot, UAV, user) triple. Cases (``--quick`` shortens the repeats):

* B = 250 one-slot plans, M = 4, K = 400: one PSO swarm of the paper per slot;
* B = 250 one-slot plans, M = 9, K = 1500: the largest sweep scenario;
* B = 25 full episodes (T = 100), M = 4, K = 400: a batch of whole plans;

each against ``uavbench.reference.slot``, the per-user loop written straight
from SPEC.md. Then a breakdown of one (250, 4, 400) block: the time of each
numpy stage of ``evaluator._rates`` and the rest of the slot score.

    python benchmarks/bench_evaluator.py [--quick]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from timing import best_time

import uavbench as ub
from uavbench import reference
from uavbench.evaluator import _rates, _safety_flags, first_argmax_middle


def batch(scenario, dep, b: int, t: int, rng):
    moves = rng.uniform(-2, 2, size=(b, t + 1, dep.n_uavs, 2))
    moves[:, 0] = 0
    pos = dep.start[None, None] + moves.cumsum(axis=1)
    power = rng.uniform(0.5, 1.0, size=(b, t, dep.n_uavs)) * scenario.params.p_max_w
    return pos, power


def reference_rate(scenario, pos, power, n_slots: int = 3) -> float:
    """Links/s of the per-user loop on the first few slots."""
    users = [tuple(u) for u in scenario.users]
    threats = [(t.center, t.radius_m) for t in scenario.threats]
    t0 = time.perf_counter()
    for s in range(n_slots):
        reference.slot(
            users,
            threats,
            scenario.params,
            [tuple(x) for x in pos[s, 1]],
            [tuple(x) for x in pos[s, 0]],
            list(power[s, 0]),
        )
    return n_slots * pos.shape[2] * scenario.n_users / (time.perf_counter() - t0)


def throughput_table(repeat: int) -> None:
    rng = np.random.default_rng(0)
    paper = ub.load_scenario("paper")
    big = ub.load_scenario("users-1500")
    cases = [
        ("PSO swarm, paper", paper, ub.deploy(paper), 250, 1),
        ("PSO swarm, users-1500", big, ub.deploy(big, n_uavs=9), 250, 1),
        ("25 episodes, paper", paper, ub.deploy(paper), 25, 100),
    ]
    print(
        f"{'case':24s} {'B':>4s} {'T':>4s} {'M':>3s} {'K':>5s} {'ms/call':>9s} "
        f"{'links/s':>10s} {'reference':>10s} {'speed-up':>9s}"
    )
    for name, sc, dep, b, t in cases:
        pos, power = batch(sc, dep, b, t, rng)
        ub.evaluate_batch(sc, pos, power)
        dt = best_time(
            lambda sc=sc, pos=pos, power=power: ub.evaluate_batch(sc, pos, power), repeat
        )
        links = b * t * dep.n_uavs * sc.n_users / dt
        ref = reference_rate(sc, pos, power)
        print(
            f"{name:24s} {b:4d} {t:4d} {dep.n_uavs:3d} {sc.n_users:5d} {dt * 1e3:9.2f} "
            f"{links:10.3g} {ref:10.3g} {links / ref:8.0f}x"
        )


def breakdown(repeat: int) -> None:
    """Time of each stage on one (N, M, K) = (250, 4, 400) block."""
    sc = ub.load_scenario("paper")
    dep = ub.deploy(sc)
    rng = np.random.default_rng(1)
    pos, power = batch(sc, dep, 250, 1, rng)
    cur, prev, pw = pos[:, 1], pos[:, 0], power[:, 0]
    p = sc.params
    users = sc.users
    h2 = (cur[:, :, 0, None] - users[:, 0]) ** 2 + (cur[:, :, 1, None] - users[:, 1]) ** 2
    buf = np.empty_like(h2)
    theta = np.arctan2(p.altitude_m, np.sqrt(h2))
    gain = np.exp(theta)
    assoc = (gain * pw[:, :, None]).argmax(axis=1)
    stages = {
        "distances (sub, square, add)": lambda: np.add(
            np.square(cur[:, :, 0, None] - users[:, 0]), np.square(cur[:, :, 1, None] - users[:, 1])
        ),
        "sqrt": lambda: np.sqrt(h2, out=buf),
        "arctan (elevation)": lambda: np.arctan(h2, out=buf),
        "exp (LoS probability)": lambda: np.exp(theta, out=buf),
        "divide x2, mul/add x5": lambda: (
            [np.divide(1.0, h2, out=buf) for _ in range(2)]
            + [np.multiply(h2, 2.0, out=buf) for _ in range(5)]
        ),
        "association (max, lowest tie)": lambda: first_argmax_middle(gain * pw[:, :, None]),
        "  (numpy argmax, for scale)": lambda: (gain * pw[:, :, None]).argmax(axis=1),
        "gather + bincount": lambda: (
            np.take_along_axis(gain, assoc[:, None, :], axis=1),
            np.bincount((assoc + 4 * np.arange(250)[:, None]).ravel(), minlength=1000),
        ),
        "log2 (rates, N*K only)": lambda: np.log2(1.0 + gain[:, 0, :]),
        "safety flags": lambda: _safety_flags(sc, cur),
        "propulsion power": lambda: ub.evaluator.propulsion_power_w(
            np.linalg.norm(cur - prev, axis=-1), p
        ),
    }
    whole = best_time(lambda: ub.slot_metrics(sc, cur, prev, pw), repeat)
    rates_only = best_time(lambda: _rates(sc, cur, pw), repeat)
    print(
        f"\nbreakdown of one (250, 4, 400) block: slot_metrics {whole * 1e3:.2f} ms, "
        f"of which _rates {rates_only * 1e3:.2f} ms"
    )
    print(f"{'stage':32s} {'ms':>7s} {'share':>6s}")
    for name, fn in stages.items():
        dt = best_time(fn, repeat)
        print(f"{name:32s} {dt * 1e3:7.3f} {100 * dt / whole:5.0f}%")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats")
    args = parser.parse_args()
    repeat = 3 if args.quick else 15
    print(f"numpy {np.__version__}, one process, one thread (elementwise ufuncs)\n")
    throughput_table(repeat)
    breakdown(repeat)


if __name__ == "__main__":
    main()
