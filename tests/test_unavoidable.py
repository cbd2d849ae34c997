"""Unavoidable violations (SPEC 11): a threat that appears over a UAV costs the slots it
needs to fly out at V_max, counted apart, and they do not make the plan infeasible; a
violation it could have avoided still does."""

from __future__ import annotations

import numpy as np
from conftest import hover

import uavbench as ub
from uavbench.scenario import with_disturbances

T0 = 8


def popup_over(tiny, point, radius_m=20.0, **more):
    block = {"center": list(point), "radius_m": radius_m, "slot": T0}
    return with_disturbances(tiny, {"popup_threat": block, **more})


def flee(tiny, start, from_slot):
    """UAV 1 flies straight +x at V_max from slot ``from_slot`` on; UAV 2 hovers."""
    plan = hover(tiny, start)
    pos = plan.positions.copy()
    step = tiny.params.max_step_m * (1 - 1e-9)
    k = np.arange(pos.shape[0]) - (from_slot - 1)
    pos[:, 0, 0] += np.clip(k, 0, None) * step
    return ub.Plan(positions=pos, tx_power_w=plan.tx_power_w)


def test_the_slots_to_fly_out_at_v_max_are_unavoidable(tiny):
    """Keep-out 20 + d_safe 10 = 30 m over a UAV, 3 m per slot: after k + 1 slots of flight
    it is 3 (k + 1) m out, inside for k + 1 <= 9: slots 8..16 are unavoidable."""
    start = np.array([[200.0, 300.0], [800.0, 700.0]])
    sc = popup_over(tiny, start[0])
    fled = ub.evaluate(sc, flee(tiny, start, T0))
    assert fled.threat_slots == 9 and fled.unavoidable_slots == 9
    stayed = ub.evaluate(sc, hover(tiny, start))
    assert stayed.threat_slots == sc.params.n_slots - T0 + 1  # 13
    assert stayed.unavoidable_slots == 9 and not stayed.feasible  # 4 avoidable slots
    late = ub.evaluate(sc, flee(tiny, start, T0 + 2))  # two slots lost before fleeing
    assert late.threat_slots == 11 and late.unavoidable_slots == 9


def test_a_threat_flown_into_later_is_avoidable(tiny):
    start = np.array([[200.0, 300.0], [800.0, 700.0]])
    sc = popup_over(tiny, [start[0, 0] + 60.0, start[0, 1]])  # 60 m ahead: reached at slot 12
    met = ub.evaluate(sc, flee(tiny, start, 2))  # flies into it
    assert met.threat_slots > 0 and met.unavoidable_slots == 0


def test_a_static_world_excuses_nothing(tiny):
    plan = hover(tiny, np.array([[500.0, 500.0], [800.0, 700.0]]))  # inside the threat
    met = ub.evaluate(tiny, plan)
    assert met.threat_slots == tiny.params.n_slots and met.unavoidable_slots == 0
    assert not met.feasible


def test_wind_can_only_shorten_the_excused_stretch(tiny):
    """The reach adds the wind's |w| dt per slot, an upper bound on how far the UAV can get:
    a tail wind of 5 m/s (1.5 m per slot) leaves 30 / 4.5 -> 6 unavoidable slots."""
    start = np.array([[200.0, 300.0], [800.0, 700.0]])
    sc = popup_over(tiny, start[0], wind={"mean_mps": [5.0, 0.0], "gust_sigma_mps": 0.0})
    plan = hover(tiny, start)
    met = ub.evaluate(sc, plan, ub.sim.make_world(sc, 2, seed=0))
    assert met.unavoidable_slots == 6
