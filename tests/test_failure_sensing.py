"""UAV failure and the sensing radius (SPEC 11): a failed UAV serves no one, draws no
power and is out of every check; its users re-associate; rate violations no surviving UAV
could avoid are counted apart; the closed loop grounds it; a sensing radius limits what
the controllers see, never the score; strict parsing; the generator's knobs."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import hover

import uavbench as ub
from uavbench import generator as gen
from uavbench.channel import channel_gain, rate_bps
from uavbench.closedloop import (
    Command,
    make_controller,
    observe,
    receding_problem,
    rollout,
    run_closed_loop,
)
from uavbench.console import result_words
from uavbench.energy import propulsion_power_w
from uavbench.env import BatchedUAVEnv
from uavbench.evaluator import POWER_TOL_W, metrics_from_steps
from uavbench.failure import latest_failure_slots, service_radius_m
from uavbench.methods import make_problem
from uavbench.registry import get_method
from uavbench.scenario import ScenarioError, build_scenario, with_disturbances
from uavbench.sim import make_world, seeded_disturbances, static_world

TF = 5
"""The failure slot of the tests."""


def two_users(tiny, right_m=800.0, area_x=1000.0, r_min_bps=None, **dist):
    """tiny with two users, (200, 500) and (``right_m``, 500), no threats, two UAVs."""
    over = {
        "users": {"hotspots": [], "trapped": {"count": 0}, "points": [[200, 500], [right_m, 500]]},
        "threats": [],
        "area_m": {"x": [0, area_x], "y": [0, 1000]},
    }
    if r_min_bps is not None:
        over["system"] = {"r_min_bps": r_min_bps}
    if dist:
        over["disturbances"] = dist
    return build_scenario({**tiny.config, **over})


def _same(a, b) -> None:
    for f in dataclasses.fields(a):
        x, y = np.asarray(getattr(a, f.name)), np.asarray(getattr(b, f.name))
        assert x.shape == y.shape and np.array_equal(x, y), f.name


# --------------------------------------------------------------------------- evaluator


def test_a_failed_uav_serves_no_one_and_draws_no_power(tiny):
    """Hand-computed: each UAV hovers over its user; from slot 5 UAV 1 is down, both users
    share UAV 0's band and power, and the fleet draws P(0) + P_max."""
    sc = two_users(tiny, failure={"uav": 1, "slot": TF})
    p = sc.params
    start = np.array([[200.0, 500.0], [800.0, 500.0]])
    met = ub.evaluate(sc, hover(sc, start))
    calm = ub.evaluate(two_users(tiny), hover(sc, start))
    before, after = slice(0, TF - 1), slice(TF - 1, None)
    assert (met.users_per_uav[before] == [1, 1]).all() and (
        met.users_per_uav[after] == [2, 0]
    ).all()
    assert (met.association[after] == 0).all()
    np.testing.assert_array_equal(met.ee_per_slot[before], calm.ee_per_slot[before])
    assert (met.comm_power_w[after, 1] == 0).all() and (met.propulsion_power_w[after, 1] == 0).all()
    hover_w = float(propulsion_power_w(np.array(0.0), p))
    np.testing.assert_allclose(met.total_power_w[after], hover_w + p.p_max_w, rtol=1e-12)
    share = (p.p_max_w / 2, p.bandwidth_hz / 2)
    near = rate_bps(channel_gain(0.0, p), *share, p)
    far = rate_bps(channel_gain(600.0, p), *share, p)
    np.testing.assert_allclose(met.rates_bps[after], [[near, far]] * 16, rtol=1e-12)
    np.testing.assert_allclose(met.ee_per_slot[after], (near + far) / (hover_w + p.p_max_w))
    assert met.feasible and met.unavoidable_rate_violations == 0


def test_a_failed_uav_is_out_of_every_check(tiny):
    """From slot 5 the dead UAV jumps onto UAV 0 (no collision, no speed violation), then
    out of the area (no bounds violation) and transmits above P_max (no power violation)."""
    sc = two_users(tiny, failure={"uav": 1, "slot": TF})
    plan = hover(sc, np.array([[200.0, 500.0], [800.0, 500.0]]))
    pos, power = plan.positions.copy(), plan.tx_power_w.copy()
    pos[TF:, 1] = pos[TF:, 0]
    pos[TF + 3 :, 1] = [-500.0, 500.0]
    power[TF - 1 :, 1] = 10.0
    met = ub.evaluate(sc, ub.Plan(pos, power))
    assert met.collision_slots == met.bounds_slots == 0
    assert met.dynamics_violations == 0 and met.valid and met.feasible
    early = pos.copy()
    early[TF - 1, 1] = pos[TF - 1, 0]  # slot 4: still up, so this is a collision (and a jump)
    met = ub.evaluate(sc, ub.Plan(early, power))
    assert met.collision_slots == 1 and met.speed_violations == 1


def test_the_acceleration_check_leaves_a_failed_uav_out(tiny):
    sc = build_scenario({**two_users(tiny).config, "system": {"a_max_mps2": 1.0}})
    failed = with_disturbances(sc, {"failure": {"uav": 1, "slot": TF}})
    plan = hover(sc, np.array([[200.0, 500.0], [800.0, 500.0]]))
    pos = plan.positions.copy()
    pos[TF + 1 :: 2, 1, 0] += 2.0  # UAV 1 jitters 2 m from slot 6 on: 20 m/s^2 turns
    jitter = ub.Plan(pos, plan.tx_power_w)
    assert ub.evaluate(sc, jitter).accel_violations > 0
    met = ub.evaluate(failed, jitter)
    assert met.accel_violations == 0 and met.max_accel_mps2 == 0.0 and met.valid


def test_an_all_alive_world_scores_bit_for_bit_as_the_static_one(tiny):
    """The per-slot path with a fleet mask of all True is the static path's numbers, and a
    scenario with a sensing radius only is scored on the static path (SPEC 11: sensing
    changes what is seen, not the world)."""
    plan = ub.run_method("loiter", tiny).plan
    world = static_world(tiny, plan.n_uavs)
    alive = dataclasses.replace(world, alive_uavs=np.ones((plan.n_slots, plan.n_uavs), bool))
    assert not alive.is_static
    base = ub.evaluate(tiny, plan)
    _same(base, ub.evaluate(tiny, plan, alive))
    _same(base, ub.evaluate(tiny, plan, world))
    seeing = with_disturbances(tiny, {"sensing": {"radius_m": 300}})
    assert seeing.disturbances.world_is_static and seeing.disturbances.any
    _same(base, ub.evaluate(seeing, plan))


def test_a_failure_is_part_of_the_world_and_not_seeded(tiny):
    sc = with_disturbances(tiny, {"failure": [{"uav": 0, "slot": 7}, {"uav": 1, "slot": 12}]})
    assert seeded_disturbances(sc) == [] and not sc.disturbances.world_is_static
    one, other = make_world(sc, 2, seed=0), make_world(sc, 2, seed=9)
    assert not one.is_static and np.array_equal(one.alive_uavs, other.alive_uavs)
    assert one.alive_uavs[:6].all() and not one.alive_uavs[6:, 0].any()
    assert one.alive_uavs[6:11, 1].all() and not one.alive_uavs[11:, 1].any()
    assert latest_failure_slots(one.alive_uavs).tolist() == [0] * 6 + [7] * 5 + [12] * 9
    assert static_world(sc, 2).alive_uavs is None and make_world(tiny, 2, 0).alive_uavs is None
    met = ub.evaluate(sc, hover(tiny, ub.deploy(tiny, seed=0).start))  # no world seed needed
    assert (met.users_per_uav[11:] == 0).all() and (met.ee_per_slot[11:] == 0).all()
    assert (met.total_power_w[11:] == 0).all()


# --------------------------------------------------------------------------- unavoidable


def _tight(tiny, gap_m, **dist):
    """Two users 1 UAV each, R_min 0.99 of the rate of two users sharing a UAV right above
    them; user 1 ``gap_m`` beyond UAV 0's service radius, and UAV 1 over it fails at 5."""
    p = tiny.params
    shared = rate_bps(channel_gain(0.0, p), p.p_max_w / 2, p.bandwidth_hz / 2, p)
    r_min = float(f"{0.99 * shared:.6g}")
    probe = two_users(tiny, r_min_bps=r_min)
    radius = service_radius_m(probe.params, POWER_TOL_W)
    right = 200.0 + radius + gap_m
    failure = {"uav": 1, "slot": TF}
    sc = two_users(tiny, right, 3000.0, r_min, failure=failure, **dist)
    return sc, hover(sc, np.array([[200.0, 500.0], [right, 500.0]]))


def test_a_user_no_survivor_can_reach_is_excused(tiny):
    """UAV 0 is 100 m beyond its service radius of user 1, 3 m a slot: in the 16 slots from
    5 on it can close 48 m, so every one of user 1's violations is unavoidable."""
    sc, plan = _tight(tiny, 100.0)
    assert service_radius_m(sc.params, POWER_TOL_W) == pytest.approx(1453.7, abs=1.0)
    met = ub.evaluate(sc, plan)
    assert met.rate_violations == met.unavoidable_rate_violations == 16
    assert (met.rates_bps[TF - 1 :, 0] >= sc.params.r_min_bps).all()  # user 0 shares, still served
    assert met.feasible


def test_a_user_a_survivor_could_reach_is_not_excused(tiny):
    """10 m beyond the radius: 3, 6 and 9 m of flight leave it out of reach in slots 5-7;
    from slot 8 on (12 m) UAV 0 could have served it, so those 13 slots count."""
    sc, plan = _tight(tiny, 10.0)
    met = ub.evaluate(sc, plan)
    assert met.rate_violations == 16 and met.unavoidable_rate_violations == 3
    assert not met.feasible
    assert "13 avoidable rate violations" in result_words(met.summary())


def test_wind_can_only_shorten_the_excused_stretch_of_a_failure(tiny):
    """A 5 m/s wind adds 1.5 m a slot to the reach (the UAVs hold their ground against
    it): 4.5 and 9 m keep user 1 out of reach, 13.5 m does not."""
    wind = {"mean_mps": [5.0, 0.0], "gust_sigma_mps": 0.0}
    sc, plan = _tight(tiny, 10.0, wind=wind)
    met = ub.evaluate(sc, plan, make_world(sc, 2, seed=0))
    assert met.valid and met.rate_violations == 16 and met.unavoidable_rate_violations == 2


def test_a_violation_before_the_failure_is_never_excused(tiny):
    sc, plan = _tight(tiny, 100.0)
    pos = plan.positions.copy()
    pos[1:TF, 1, 1] += 1600.0  # UAV 1 out of its user's reach before it fails: avoidable
    met = ub.evaluate(sc, ub.Plan(pos, plan.tx_power_w))
    assert met.rate_violations == 16 + TF - 1 and met.unavoidable_rate_violations == 16


# --------------------------------------------------------------------------- closed loop


@dataclasses.dataclass
class Eastward:
    """Flies every UAV east at 5 m/s and records what it was shown."""

    last_flops: float = 0.0
    seen: list = dataclasses.field(default_factory=list)

    def reset(self, obs) -> None:
        pass

    def act(self, obs) -> Command:
        self.seen.append(obs)
        m = len(obs.positions_m)
        return Command(np.tile([5.0, 0.0], (m, 1)), np.full(m, 1.0))


def test_the_closed_loop_grounds_a_failed_uav_and_tells_the_controllers(tiny):
    sc = two_users(tiny, failure={"uav": 1, "slot": TF})
    ctrl = Eastward()
    run = rollout(sc, ctrl, np.array([[200.0, 300.0], [600.0, 700.0]]), seed=0)
    pos, power = run.plan.positions, run.plan.tx_power_w
    assert (pos[TF - 1 :, 1] == pos[TF - 1, 1]).all() and (power[TF - 1 :, 1] == 0).all()
    assert (np.diff(pos[:, 0, 0]) > 0).all() and (power[:, 0] == 1.0).all()
    alive = {obs.slot: obs.alive_uavs.tolist() for obs in ctrl.seen}
    assert alive[TF - 1] == [True, True] and alive[TF] == [True, False]
    assert ub.evaluate(sc, run.plan, run.world).valid


def test_the_receding_problem_is_the_survivors(tiny):
    sc = two_users(tiny, failure={"uav": 1, "slot": TF})
    world = make_world(sc, 2, seed=0)
    pos = np.broadcast_to(np.array([[200.0, 300.0], [600.0, 700.0]]), (21, 2, 2))
    sub = receding_problem(make_problem(sc), observe(sc, world, pos, TF - 1, None), 5, None)
    assert sub.n_uavs == 1 and sub.deployment.assignment.tolist() == [0, 0]
    np.testing.assert_array_equal(sub.start, pos[0, :1])


@dataclasses.dataclass
class Unaware:
    """A controller shown no failure (``alive_uavs`` None): what an MPC did before it
    used the failures it is told of."""

    inner: object

    @property
    def last_flops(self) -> float:
        return self.inner.last_flops

    def reset(self, obs) -> None:
        self.inner.reset(dataclasses.replace(obs, alive_uavs=None))

    def act(self, obs) -> Command:
        return self.inner.act(dataclasses.replace(obs, alive_uavs=None))


def test_the_mpc_replans_for_the_survivors_when_a_uav_fails(tiny):
    """When UAV 1 fails, the SCA MPC solves again for UAV 0 alone, which now serves both
    users: one solve more than in the same world without the failure, and a higher EE than
    the same MPC shown no failure (measured 10.015 against 10.000 Mbit/J)."""
    sc = two_users(tiny, right_m=600.0, failure={"uav": 1, "slot": TF})
    aware = run_closed_loop("sca", sc, 0, "replan", "quick")
    calm = run_closed_loop("sca", two_users(tiny, right_m=600.0), 0, "replan", "quick")
    assert len(aware.stats["mpc_solve_s"]) == len(calm.stats["mpc_solve_s"]) + 1
    spec = get_method("sca")
    problem = make_problem(sc)
    ctrl = make_controller("replan", spec, problem, spec.resolve_budget("quick"), 0)
    blind = rollout(sc, Unaware(ctrl), problem.start, seed=0)
    assert aware.metrics.feasible and aware.metrics.ee > ub.evaluate(sc, blind.plan, blind.world).ee


def test_the_environment_scores_a_failure_as_the_evaluator_does(tiny):
    sc = with_disturbances(tiny, {"failure": {"uav": 0, "slot": TF}})
    env = BatchedUAVEnv(sc, n_envs=2, seed=5)
    env.reset()
    rng = np.random.default_rng(0)
    t = sc.params.n_slots
    steps = [env.step(rng.uniform(size=(2, env.n_uavs, 3)))[3]["slot_metrics"] for _ in range(t)]
    assert (steps[-1].users_per_uav[:, 0] == 0).all() and (steps[-1].propulsion_w[:, 0] == 0).all()
    own = metrics_from_steps(sc, steps, env.positions_history.swapaxes(0, 1), None, env.world(0))
    for i in range(2):
        assert env.world(i).alive_uavs is not None
        assert ub.evaluate(sc, env.plan(i)).summary() == own[i].summary()


# --------------------------------------------------------------------------- sensing


def test_without_a_sensing_radius_observe_is_unchanged(tiny):
    world = make_world(tiny, 2, seed=0)
    obs = observe(tiny, world, np.zeros((21, 2, 2)), 0, None)
    assert obs.users_m is tiny.users and obs.active is None and obs.alive_uavs is None
    assert len(obs.keep_out_m) == len(tiny.threats)


def test_the_sensing_radius_shows_only_what_is_near_a_live_uav(tiny):
    sc = with_disturbances(tiny, {"sensing": {"radius_m": 150}, "failure": {"uav": 1, "slot": TF}})
    world = make_world(sc, 2, seed=0)
    pos = np.broadcast_to(np.array([[250.0, 300.0], [750.0, 700.0]]), (21, 2, 2))
    first = observe(sc, world, pos, 0, None)
    near = (np.linalg.norm(tiny.users[:, None] - pos[0][None], axis=-1) <= 150).any(axis=1)
    assert 0 < near.sum() < tiny.n_users
    np.testing.assert_array_equal(first.users_m, tiny.users[near])
    assert first.active is None and len(first.keep_out_m) == 0  # the zone's edge is 170 m off
    down = observe(sc, world, pos, TF - 1, None)  # deciding for slot 5: UAV 1 is down
    alone = np.linalg.norm(tiny.users - pos[0, 0], axis=-1) <= 150
    np.testing.assert_array_equal(down.users_m, tiny.users[alone])
    wider = with_disturbances(tiny, {"sensing": {"radius_m": 200}})
    assert len(observe(wider, make_world(wider, 2, 0), pos, 0, None).keep_out_m) == 1


def test_a_fleet_that_sees_no_one_gets_a_well_formed_problem(tiny):
    sc = with_disturbances(tiny, {"sensing": {"radius_m": 5}})
    pos = np.broadcast_to(np.array([[990.0, 10.0], [10.0, 990.0]]), (21, 2, 2))
    obs = observe(sc, make_world(sc, 2, seed=0), pos, 3, None)
    np.testing.assert_array_equal(obs.users_m, pos[3, :1])  # a placeholder, switched off
    assert obs.active.tolist() == [False] and len(obs.keep_out_m) == 0
    sub = receding_problem(make_problem(tiny), obs, 5, None)
    assert sub.scenario.n_users == 1 and sub.deployment.assignment.shape == (1,)
    assert sub.scenario.params.n_slots == 5 and not sub.scenario.threats


# --------------------------------------------------------------------------- schema


@pytest.mark.parametrize(
    ("part", "message"),
    [
        ({"failure": {"uav": 0}}, r"disturbances.failure: missing key\(s\) \['slot'\]"),
        ({"failure": {"uav": 0, "slot": 3, "when": 1}}, "unknown key"),
        ({"failure": {"uav": 0, "slot": 1}}, "failure.slot must be >= 2"),
        ({"failure": {"uav": 0, "slot": 21}}, "failure.slot must be <= T = 20"),
        ({"failure": {"uav": -1, "slot": 3}}, "failure.uav must be >= 0"),
        ({"failure": {"uav": 1.5, "slot": 3}}, "failure.uav must be an integer"),
        ({"failure": {"uav": 2, "slot": 3}}, r"uav = 2 is not a UAV of the fleet \(uavs.count\)"),
        ({"failure": []}, "failure must be a non-empty list of mappings"),
        (
            {"failure": [{"uav": 0, "slot": 3}, {"uav": 0, "slot": 9}]},
            r"failure\[1\].uav = 0 fails twice",
        ),
        ({"sensing": {"radius_m": 0}}, "sensing.radius_m must be > 0"),
        ({"sensing": {"radius_m": "far"}}, "sensing.radius_m must be a number"),
        ({"sensing": {}}, "missing key"),
    ],
)
def test_bad_failures_and_sensing_are_refused_in_one_line(tiny, part, message):
    with pytest.raises(ScenarioError, match=message) as err:
        with_disturbances(tiny, part)
    assert "\n" not in str(err.value)


def test_the_fleet_of_an_auto_scenario_is_checked_when_the_world_is_made(tiny):
    auto = {**tiny.config, "uavs": {**tiny.config["uavs"], "count": "auto", "max": 4}}
    with pytest.raises(ScenarioError, match=r"not a UAV of the largest fleet \(uavs.max\)"):
        build_scenario({**auto, "disturbances": {"failure": {"uav": 4, "slot": 3}}})
    sc = build_scenario({**auto, "disturbances": {"failure": {"uav": 3, "slot": 3}}})
    with pytest.raises(ScenarioError, match=r"uav = 3 is not a UAV of this run's fleet \(2 UAV"):
        make_world(sc, 2, seed=0)


# --------------------------------------------------------------------------- generator

SMALL = {"users": 80, "slots": 12}


def test_the_failure_family_fails_the_busiest_uav_deterministically():
    raw = gen.generate("failure", 3, SMALL)
    text = gen.instance_text(raw)
    assert text == gen.instance_text(gen.generate("failure", 3, dict(SMALL)))
    assert raw["generator"]["version"] == 3 and set(gen.V3_KNOBS) <= set(raw["generator"]["knobs"])
    sc = build_scenario(raw)
    sizes = ub.deploy(sc, seed=0).cluster_sizes
    assert raw["disturbances"]["failure"] == {"uav": int(np.argmax(sizes)), "slot": 6}
    assert sc.disturbances.failure[0].slot == 6 and not sc.disturbances.world_is_static


def test_the_sensing_knob_and_the_version_3_rule():
    seeing = gen.generate("static", 3, {**SMALL, "sensing_radius_m": 500})
    assert seeing["disturbances"] == {"sensing": {"radius_m": 500.0}}
    assert seeing["generator"]["version"] == 3
    off = {**SMALL, "fail_slot_frac": 0, "sensing_radius_m": 0}
    for family in ("spreading", "storm"):  # version 3 off: version 2's (or 1's) bytes
        plain = gen.instance_text(gen.generate(family, 3, SMALL))
        assert gen.instance_text(gen.generate(family, 3, off)) == plain
        assert "fail_slot_frac" not in plain
    with pytest.raises(gen.GeneratorError, match=r"fail_slot_frac = 0.95 is outside"):
        gen.generate("failure", 3, {**SMALL, "fail_slot_frac": 0.95})
