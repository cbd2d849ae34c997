"""Overhead of the closed-loop track (uavbench.closedloop), excluding the controller.

On ``paper`` (M = 4, K = 400, T = 100) with every disturbance on (wind with gusts, GPS
noise, walking users, 20 % on/off users, a pop-up threat, a compute rate), a
controller that returns a fixed command flies the episode. Reported per slot:

* the rollout loop (observation, command checks, motion, delays) minus the
  controller's own time, and drawing the world (:func:`uavbench.sim.make_world`, once
  per episode): together the rollout's overhead;
* scoring the realised plan in its world against scoring a plan in the static world;

and, for scale, one evaluator slot call (``score_slots`` of one slot). Target: the
rollout overhead per slot at most 2x that slot call.

    python benchmarks/bench_closedloop.py [--quick]
"""

from __future__ import annotations

import argparse

import numpy as np
from timing import best_time

import uavbench as ub
from uavbench.closedloop import Command, rollout
from uavbench.evaluator import score_slots
from uavbench.sim import make_world

ALL = {
    "wind": {"mean_mps": [3, 0], "gust_sigma_mps": 1},
    "gps": {"sigma_m": 5},
    "mobility": {"speed_mps": 1.5},
    "activity": {"off_fraction": 0.2},
    "popup_threat": {"center": [3240, 600], "radius_m": 25, "slot": 20},
    "compute": {"preset": "jetson-orin-nano"},
}


class Fixed:
    """Loiter-speed circles' first command, forever: a controller that costs nothing."""

    def __init__(self, m: int, p_max_w: float):
        self.cmd = Command(np.tile([[5.0, 0.0]], (m, 1)), np.full(m, p_max_w))
        self.last_flops = 0.0

    def reset(self, obs):
        pass

    def act(self, obs):
        return self.cmd


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats")
    args = ap.parse_args()
    repeat = 3 if args.quick else 10
    sc = ub.load_scenario("paper", overrides={"disturbances": ALL})
    calm = ub.load_scenario("paper")
    start = ub.deploy(calm, seed=0).start
    m, t = start.shape[0], sc.params.n_slots
    ctrl = Fixed(m, sc.params.p_max_w)
    world = make_world(sc, m, seed=0)

    def fly():
        return rollout(sc, ctrl, start, seed=0, world=world)

    run = fly()
    loop_s = best_time(fly, repeat) - sum(run.decide_s)
    world_s = best_time(lambda: make_world(sc, m, seed=0), repeat)
    scored_world = best_time(lambda: ub.evaluate(sc, run.plan, world), repeat)
    scored_static = best_time(lambda: ub.evaluate(calm, run.plan), repeat)
    pos, prev = run.plan.positions[1:2], run.plan.positions[:1]
    one_slot = best_time(lambda: score_slots(calm, pos, prev, run.plan.tx_power_w[:1]), 50)
    print(f"paper, M = {m}, K = {sc.n_users}, T = {t}, every disturbance on")
    print(f"  one evaluator slot call (score_slots, 1 slot): {1e6 * one_slot:8.1f} us")
    per = loop_s / t
    print(f"  rollout loop per slot, controller excluded:    {1e6 * per:8.1f} us")
    print(f"  drawing the world, per slot:                   {1e6 * world_s / t:8.1f} us")
    total = per + world_s / t
    print(
        f"  rollout overhead per slot (loop + world):      {1e6 * total:8.1f} us "
        f"({total / one_slot:.2f}x the slot call; target <= 2x)"
    )
    print(f"  scoring in the world, per slot:                {1e6 * scored_world / t:8.1f} us")
    print(f"  scoring in the static world, per slot:         {1e6 * scored_static / t:8.1f} us")


if __name__ == "__main__":
    main()
