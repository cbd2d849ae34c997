"""The closed-loop track (SPEC 10): disturbances, the per-slot world, the evaluator on it,
controllers, decision delays, the runner and the report."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from conftest import hover
from hypothesis import given, settings
from hypothesis import strategies as st

import uavbench as ub
from uavbench import reference
from uavbench.closedloop import (
    Command,
    ControllerError,
    ReplayController,
    decision_delay,
    observe,
    rollout,
    run_closed_loop,
)
from uavbench.disturbances import COMPUTE_PRESETS, Compute
from uavbench.evaluator import SlotMetrics, score_slots
from uavbench.registry import get_method
from uavbench.scenario import ScenarioError, without_disturbances
from uavbench.sim import SlotWorld, fly, make_world, static_world, walk_users

DIST = "disturbances"


def disturbed(name: str, **parts):
    return ub.load_scenario(name, overrides={DIST: parts})


def _same(a, b) -> None:
    """Every field of two Metrics bit for bit."""
    for f in dataclasses.fields(a):
        x, y = np.asarray(getattr(a, f.name)), np.asarray(getattr(b, f.name))
        assert x.shape == y.shape and np.array_equal(x, y), f.name


# --------------------------------------------------------------------------- equivalence


def test_static_world_is_bit_for_bit(paper):
    """A world without disturbances is recognised as static and scored on the static
    path, so its numbers are the static ones bit for bit (the per-slot path agrees only
    to rounding: test_explicit_calm_world_matches_the_static_path)."""
    plan = ub.run_method("loiter", paper).plan
    world = static_world(paper, plan.n_uavs)
    assert world.is_static and world.slots(np.arange(plan.n_slots)) is None
    _same(ub.evaluate(paper, plan), ub.evaluate(paper, plan, world))


def test_empty_section_and_compute_only_leave_scoring_unchanged(paper):
    plan = ub.run_method("loiter", paper).plan
    base = ub.evaluate(paper, plan)
    for d in ({}, {"gps": {"sigma_m": 0}}, {"compute": {"preset": "stm32h7"}}):
        sc = ub.load_scenario("paper", overrides={DIST: d})
        _same(base, ub.evaluate(sc, plan, make_world(sc, plan.n_uavs, seed=3)))


def test_explicit_calm_world_matches_the_static_path(paper):
    """The per-slot code path with today's users, everyone active, zero wind and every
    threat in force gives today's numbers (to rounding of the airspeed)."""
    plan = ub.run_method("loiter", paper).plan
    t, m = plan.n_slots, plan.n_uavs
    pos, prev = plan.positions[1:], plan.positions[:-1]
    world = SlotWorld(
        users_m=np.broadcast_to(paper.users, (t,) + paper.users.shape),
        active=np.ones((t, paper.n_users), dtype=bool),
        wind_mps=np.zeros((t, 2)),
        threat_centers_m=paper.threat_centers_m,
        keep_out_m=paper.keep_out_radii_m,
        threat_active=np.ones((t, len(paper.threats)), dtype=bool),
    )
    a = score_slots(paper, pos, prev, plan.tx_power_w)
    b = score_slots(paper, pos, prev, plan.tx_power_w, world)
    for f in dataclasses.fields(SlotMetrics):
        np.testing.assert_allclose(getattr(b, f.name), getattr(a, f.name), rtol=1e-12)
    assert m == 4


def test_replay_in_a_calm_world_reproduces_the_open_loop_scores(paper):
    result = ub.run_method("loiter", paper)
    run = rollout(
        paper, ReplayController(result.plan, paper.params.slot_s), result.plan.positions[0], 0
    )
    assert run.delay_slots == 1 and run.n_decisions == paper.params.n_slots
    np.testing.assert_allclose(run.plan.positions, result.plan.positions, atol=1e-9)
    again = ub.evaluate(paper, run.plan, run.world)
    assert again.ee == pytest.approx(result.metrics.ee, rel=1e-12)
    assert again.feasible == result.metrics.feasible


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**16),
    off=st.floats(0.0, 0.9),
    wind=st.floats(-8.0, 8.0),
)
def test_disturbed_slot_matches_the_reference_loop(tiny, seed, off, wind):
    """score_slots with moving users, activity and wind against the naive loop."""
    rng = np.random.default_rng(seed)
    p = tiny.params
    prev = rng.uniform(0, 1000, size=(1, 2, 2))
    pos = prev + rng.uniform(-3, 3, size=prev.shape)
    power = rng.uniform(0, p.p_max_w, size=(1, 2))
    users = tiny.users + rng.normal(0, 20, size=tiny.users.shape)
    active = rng.uniform(size=tiny.n_users) >= off
    world = SlotWorld(users_m=users[None], active=active[None], wind_mps=np.array([[wind, 0.5]]))
    got = score_slots(tiny, pos, prev, power, world)
    threats = [(t.center, t.radius_m) for t in tiny.threats]
    want = reference.slot(
        users.tolist(),
        threats,
        p,
        pos[0].tolist(),
        prev[0].tolist(),
        power[0].tolist(),
        active.tolist(),
        (wind, 0.5),
    )
    for f in dataclasses.fields(SlotMetrics):
        g = np.asarray(getattr(got, f.name))[0]
        w = np.asarray(want[f.name])
        if f.name == "association":  # inactive users' association is not defined
            g, w = g[active], w[active]
        np.testing.assert_allclose(g, w, rtol=1e-9, atol=1e-9, err_msg=f.name)


# --------------------------------------------------------------------------- the world


def test_wind_only_drift_by_hand(tiny):
    """A fleet commanding zero airspeed in a steady 3 m/s east wind drifts 0.9 m per slot,
    flies at airspeed 0 (propulsion P(0)) and is scored at its true positions."""
    sc = disturbed("tiny", wind={"mean_mps": [3, 0]})
    start = ub.deploy(sc, seed=0).start
    calm = hover(tiny, start)
    run = rollout(sc, ReplayController(calm, sc.params.slot_s), start, seed=0)
    t = sc.params.n_slots
    drift = np.arange(t + 1)[:, None, None] * np.array([0.9, 0.0])
    np.testing.assert_allclose(run.plan.positions, start + drift, atol=1e-12)
    met = ub.evaluate(sc, run.plan, run.world)
    np.testing.assert_allclose(met.speeds_mps, 0.0, atol=1e-12)
    p0 = float(ub.energy.propulsion_power_w(np.array(0.0), sc.params))
    np.testing.assert_allclose(met.propulsion_power_w, p0)
    assert met.speed_violations == 0
    # the same plan in still air flew 3 m/s: it pays P(3)
    still = ub.evaluate(tiny, run.plan)
    np.testing.assert_allclose(still.speeds_mps, 3.0)


def test_fly_saturates_airspeed_and_adds_wind(tiny):
    p = tiny.params
    new, air = fly(np.zeros((1, 2)), np.array([[30.0, 40.0]]), np.array([1.0, -1.0]), p)
    assert np.linalg.norm(air) == pytest.approx(p.v_max_mps * p.slot_s, abs=1e-8)
    np.testing.assert_allclose(new - air, [[0.3, -0.3]])


def test_wind_can_push_a_uav_into_a_threat_and_it_counts(tiny):
    # a UAV 5 m west of threat 1's keep-out edge, holding still in a 5 m/s east wind
    c, r = tiny.threats[0].center, tiny.threats[0].radius_m + tiny.params.d_safe_m
    start = np.array([[c[0] - r - 5.0, c[1]], [100.0, 100.0]])
    sc = disturbed("tiny", wind={"mean_mps": [5, 0]})
    run = rollout(sc, ReplayController(hover(tiny, start), 0.3), start, seed=0)
    met = ub.evaluate(sc, run.plan, run.world)
    assert met.threat_slots == sc.params.n_slots - 3  # 1.5 m per slot: inside from slot 4
    assert not met.feasible


@settings(max_examples=15, deadline=None)
@given(speed=st.floats(0.0, 30.0), memory=st.floats(0.0, 0.99), seed=st.integers(0, 1000))
def test_walking_users_stay_in_the_area_and_on_their_side_of_threats(paper, speed, memory, seed):
    mob = ub.disturbances.Mobility(speed_mps=speed, memory=memory)
    paths = walk_users(paper, mob, np.random.default_rng(seed))
    assert paths.shape == (paper.params.n_slots, paper.n_users, 2)
    assert ub.geometry.inside_area(paths, paper.params.area_m).all()
    d0 = np.linalg.norm(paper.users[:, None] - paper.threat_centers_m[None], axis=-1)
    inside0 = d0 < paper.threat_radii_m
    d = np.linalg.norm(paths[:, :, None] - paper.threat_centers_m[None, None], axis=-1)
    assert ((d < paper.threat_radii_m) == inside0[None]).all()


def test_activity_chain_matches_its_stationary_share():
    act = ub.disturbances.Activity(off_fraction=0.2, mean_off_slots=5)
    on = ub.sim.activity_series(act, 2000, 500, np.random.SeedSequence(1))
    assert 1 - on.mean() == pytest.approx(0.2, abs=0.01)
    assert act.p_on_to_off / (act.p_on_to_off + act.p_off_to_on) == pytest.approx(0.2)


def test_inactive_users_do_not_count(tiny):
    sc = disturbed("tiny", activity={"off_fraction": 0.5})
    plan = hover(tiny, ub.deploy(tiny, seed=0).start)
    world = make_world(sc, plan.n_uavs, seed=0)
    met = ub.evaluate(sc, plan, world)
    assert (met.rates_bps[~world.active] == 0).all()
    below = (met.rates_bps < sc.params.r_min_bps) & world.active
    assert met.rate_violations == below.sum()  # active user-slots only
    assert met.rate_violation_pct == pytest.approx(100.0 * below.sum() / world.active.sum())
    served = met.users_per_uav.sum(axis=1)
    np.testing.assert_array_equal(served, world.active.sum(axis=1))


def test_popup_threat_counts_from_its_slot(tiny):
    t0 = 8
    start = np.array([[100.0, 100.0], [900.0, 900.0]])
    sc = disturbed("tiny", popup_threat={"center": [100, 100], "radius_m": 20, "slot": t0})
    plan = hover(tiny, start)
    world = make_world(sc, 2, seed=0)
    met = ub.evaluate(sc, plan, world)
    assert met.threat_slots == sc.params.n_slots - t0 + 1
    penalised = ub.evaluate(tiny, plan).reward_per_slot - met.reward_per_slot > 0
    np.testing.assert_array_equal(np.flatnonzero(penalised) + 1, np.arange(t0, 21))
    # the controllers know it from t0 on
    assert len(observe(sc, world, plan.positions, t0 - 2, None).keep_out_m) == 1
    assert len(observe(sc, world, plan.positions, t0 - 1, None).keep_out_m) == 2


def test_common_random_numbers(paper):
    both = disturbed("paper", wind={"mean_mps": [1, 1], "gust_sigma_mps": 2}, gps={"sigma_m": 5})
    wind_only = disturbed("paper", wind={"mean_mps": [1, 1], "gust_sigma_mps": 2})
    a, b = make_world(both, 4, seed=7), make_world(both, 4, seed=7)
    np.testing.assert_array_equal(a.wind_mps, b.wind_mps)
    np.testing.assert_array_equal(a.gps_noise_m, b.gps_noise_m)
    np.testing.assert_array_equal(a.wind_mps, make_world(wind_only, 4, seed=7).wind_mps)
    assert not np.array_equal(a.wind_mps, make_world(both, 4, seed=8).wind_mps)


def test_gust_statistics(paper):
    sc = disturbed("paper", wind={"gust_sigma_mps": 2.0, "gust_tau_s": 1.0})
    w = np.concatenate([make_world(sc, 1, seed=s).wind_mps for s in range(200)])
    assert w.std() == pytest.approx(2.0, rel=0.05)
    assert abs(w.mean()) < 0.15


# --------------------------------------------------------------------------- delays


@pytest.mark.parametrize(
    "flops, rate, want",
    [(0, 1e9, 1), (3e8, 1e9, 1), (3e8 + 1, 1e9, 2), (9e8, 1e9, 3), (1e12, None, 1)],
)
def test_decision_delay_from_op_counts(flops, rate, want):
    compute = None if rate is None else Compute(rate)
    assert decision_delay(flops, compute, 0.3) == want


def test_presets_are_the_documented_rates():
    assert COMPUTE_PRESETS["jetson-orin-nano"] == 1024 * 2 * 625e6
    assert COMPUTE_PRESETS["stm32h7"] == 2 * 480e6


class _Counting:
    """Decision j commands 1 m/s east times (j + 1) and costs ``flops``."""

    def __init__(self, flops):
        self.last_flops, self.flops, self.j, self.seen = 0.0, flops, 0, []

    def reset(self, obs):
        self.j = 0

    def act(self, obs):
        self.seen.append((obs.slot, obs.flown_from, obs.hold_slots))
        self.j += 1
        self.last_flops = self.flops
        return Command(np.tile([[float(self.j), 0.0]], (2, 1)), np.full(2, 0.1))


def test_rollout_holds_commands_for_the_delay(tiny):
    # 6e8 FLOP at 1e9 FLOP/s over 0.3 s slots: d = 2
    sc = disturbed("tiny", compute={"flops_per_s": 1e9})
    start = np.array([[100.0, 100.0], [900.0, 900.0]])
    run = rollout(sc, _Counting(6e8), start, seed=0)
    assert run.delay_slots == 2
    speeds = np.diff(run.plan.positions[:, 0, 0]) / 0.3
    # pre-flight decision 1 fixes d; decision 2, also from q_0 and held 2d - 1 = 3 slots,
    # flies slots 1-3; then decision j (from q_(2j-4)) from slot 2j - 2 on
    want = [2, 2, 2, 3, 3, 4, 4, 5, 5, 6, 6, 7, 7, 8, 8, 9, 9, 10, 10, 10]
    np.testing.assert_allclose(speeds, want)
    fast = rollout(sc, _Counting(1.0), start, seed=0)
    assert fast.delay_slots == 1
    fast_speeds = np.diff(fast.plan.positions[:, 0, 0]) / 0.3  # decision j flies slot j
    np.testing.assert_allclose(fast_speeds, np.minimum(np.arange(1, 21), 10.0), rtol=1e-8)


def test_each_decision_knows_when_and_how_long_it_flies(tiny):
    # 8e8 FLOP at 1e9 FLOP/s over 0.3 s slots: d = 3; decision j >= 1 from q_(3j) flies
    # slots 3j + 3 .. 3j + 5; one from q_18 would fly from slot 21 > T and is not made.
    # The pre-flight decision is made twice: once to count its FLOPs (d), once knowing
    # that its command is held for slots 1 .. 2d - 1 = 5
    sc = disturbed("tiny", compute={"flops_per_s": 1e9})
    ctrl = _Counting(8e8)
    run = rollout(sc, ctrl, np.array([[100.0, 100.0], [900.0, 900.0]]), seed=0)
    assert run.delay_slots == 3 and run.n_decisions == 7
    want = [(1, 1, 1), (1, 1, 5), (4, 6, 3), (7, 9, 3), (10, 12, 3), (13, 15, 3), (16, 18, 3)]
    assert ctrl.seen == want
    nominal = _Counting(1.0)
    rollout(sc, nominal, np.array([[100.0, 100.0], [900.0, 900.0]]), seed=0)
    assert nominal.seen == [(s, s, 1) for s in range(1, 21)]


@pytest.mark.parametrize(
    "bad",
    [
        Command(np.full((2, 2), np.nan), np.ones(2)),
        Command(np.zeros((3, 2)), np.ones(2)),
        "not a command",
    ],
)
def test_a_bad_command_is_an_error(tiny, bad):
    class Bad:
        last_flops = 0.0

        def reset(self, obs):
            pass

        def act(self, obs):
            return bad

    with pytest.raises(ControllerError):
        rollout(tiny, Bad(), np.array([[100.0, 100.0], [900.0, 900.0]]), seed=0)


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    "section, match",
    [
        ({"bogus": {}}, "unknown key"),
        ({"gps": {"sigma_m": -1}}, "sigma_m must be >= 0"),
        ({"wind": {"gust_sigma_mps": -2}}, "gust_sigma_mps must be >= 0"),
        ({"mobility": {"speed_mps": -1.5}}, "speed_mps must be >= 0"),
        ({"mobility": {"memory": 1.0}}, "memory must be < 1"),
        ({"activity": {"off_fraction": 1.0}}, "off_fraction must be < 1"),
        ({"activity": {"off_fraction": 0.95, "mean_off_slots": 10}}, "at most 0.9091"),
        ({"popup_threat": {"center": [10, 10], "radius_m": 5, "slot": 1}}, "slot must be >= 2"),
        ({"popup_threat": {"center": [9000, 0], "radius_m": 5, "slot": 3}}, "outside the area"),
        ({"popup_threat": {"center": [10, 10], "radius_m": 5, "slot": 21}}, "<= T = 20"),
        ({"compute": {"flops_per_s": 0}}, "flops_per_s must be > 0"),
        ({"compute": {"preset": "cray"}}, "preset must be one of"),
        ({"wind": {"mean_mps": [1]}}, "pair"),
    ],
)
def test_bad_disturbances_are_one_line_errors(section, match):
    with pytest.raises(ScenarioError, match=match) as info:
        ub.load_scenario("tiny", overrides={DIST: section})
    assert "\n" not in str(info.value)


def test_open_loop_refuses_a_disturbed_scenario():
    sc = disturbed("tiny", wind={"mean_mps": [1, 0]})
    with pytest.raises(ValueError, match="closed loop"):
        ub.run_method("hover", sc)
    assert without_disturbances(sc).hash == ub.load_scenario("tiny").hash


def test_cli_bad_disturbance_exits_2(tmp_path, capsys):
    from uavbench.cli import main

    path = tmp_path / "bad.yaml"
    text = (ub.scenario.SCENARIO_DIR / "tiny.yaml").read_text()
    path.write_text(text + "disturbances: {gps: {sigma_m: -5}}\n")
    assert main(["scenario", "show", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert "sigma_m must be >= 0" in err and "\n" not in err


# --------------------------------------------------------------------------- methods


@pytest.mark.parametrize("controller", ["replay", "track"])
def test_heuristics_replay_and_track(controller):
    sc = disturbed("tiny", wind={"mean_mps": [2, 0]}, gps={"sigma_m": 2})
    res = run_closed_loop("loiter", sc, seed=1, controller=controller)
    assert res.stats["controller"] == controller and res.stats["delay_slots"] == 1
    again = ub.evaluate(sc, res.plan, make_world(sc, res.plan.n_uavs, 1))
    assert again.ee == res.metrics.ee


def test_tracking_pulls_back_against_the_wind():
    sc = disturbed("tiny", wind={"mean_mps": [2, 0]})
    replay = run_closed_loop("hover", sc, seed=0, controller="replay")
    track = run_closed_loop("hover", sc, seed=0, controller="track")
    start = replay.plan.positions[0]
    assert np.abs(replay.plan.positions[-1] - start).max() > 10
    assert np.abs(track.plan.positions[-1] - start).max() < 2.0


def test_pso_replans_from_the_measured_state():
    sc = disturbed("tiny", popup_threat={"center": [250, 300], "radius_m": 5, "slot": 5})
    res = run_closed_loop("gpso", sc, seed=0, controller="replan")
    assert res.stats["controller"] == "replan" and res.stats["decisions"] == 20
    cfg = get_method("gpso").resolve_budget("quick")
    m, k = res.plan.n_uavs, sc.n_users
    # the pre-flight decision: one swarm of N_p x I evaluations, one threat known (the
    # pop-up comes at slot 5), FLOP_PER_LINK = 60 per counted operation
    evals = cfg.n_particles * cfg.iterations
    assert res.stats["decision_flops"] == evals * (m * k + m * m + m * 1) * 60


def test_replan_needs_a_feedback_form():
    with pytest.raises(ValueError, match="no feedback form"):
        run_closed_loop("hover", ub.load_scenario("tiny"), controller="replan")


@pytest.mark.parametrize("method", ["nlp", "sca"])
def test_mpc_re_solves_on_a_receding_horizon(method):
    sc = disturbed("tiny", mobility={"speed_mps": 3.0})
    cfg = {"mpc_horizon": 8, "mpc_every": 5}
    res = run_closed_loop(method, sc, seed=0, controller="replan", config=cfg)
    assert len(res.stats["mpc_solve_s"]) == 4  # slots 1, 6, 11, 16
    assert len(res.stats["mpc_statuses"]) == 4
    assert res.metrics.dynamics_violations == 0


def _scripted_mpc(tiny, horizon=20, every=10, stats=None):
    """An MpcController whose solver plans move j = (j + 1, 0) m per UAV at power
    (j + 1) / 100 W, from whatever start it is given; ``solves`` counts its calls."""
    from uavbench.closedloop import MpcController
    from uavbench.methods import Solution, make_problem

    solves = []

    def solve(sub, settings, seed):
        solves.append(sub)
        m = sub.n_uavs
        moves = np.zeros((horizon, m, 2))
        moves[:, :, 0] = np.arange(1, horizon + 1)[:, None]
        start = sub.deployment.start
        positions = np.concatenate([start[None], start + np.cumsum(moves, axis=0)])
        power = np.repeat(np.arange(1, horizon + 1)[:, None] / 100, m, axis=1)
        return Solution(ub.Plan(positions, power), stats or {"status": "ok"}, op_counts={})

    problem = make_problem(tiny)
    ctrl = MpcController(solve, problem, None, 0, horizon, every, lambda ops, links: 1.0)
    return ctrl, solves, problem


def _obs(problem, slot, effect=0, hold=1, threats=None):
    from uavbench.closedloop import Observation

    sc = problem.scenario
    centers = sc.threat_centers_m if threats is None else threats[0]
    keep_out = sc.keep_out_radii_m if threats is None else threats[1]
    return Observation(slot, problem.start, None, sc.users, None, centers, keep_out, effect, hold)


def test_mpc_aims_its_command_at_the_slots_it_flies(tiny):
    ctrl, solves, problem = _scripted_mpc(tiny)
    dt = tiny.params.slot_s
    ctrl.reset(_obs(problem, 1))
    first = ctrl.act(_obs(problem, 1))  # solved now: plan move 0 is slot 1's
    np.testing.assert_array_equal(first.air_velocity_mps[:, 0], 1.0 / dt)
    np.testing.assert_array_equal(first.tx_power_w, 0.01)
    # decided for slot 4, flown from slot 6 for 3 slots: plan moves 5, 6, 7 (6, 7, 8 m)
    late = ctrl.act(_obs(problem, 4, effect=6, hold=3))
    assert len(solves) == 1
    np.testing.assert_allclose(late.air_velocity_mps[:, 0], 7.0 / dt)
    np.testing.assert_allclose(late.tx_power_w, 0.07)
    # without a delay the command is the plan's move of its own slot
    assert ctrl.act(_obs(problem, 4)).air_velocity_mps[0, 0] == 4.0 / dt


def test_mpc_re_solves_when_a_threat_pops_up(tiny):
    ctrl, solves, problem = _scripted_mpc(tiny)
    sc = problem.scenario
    ctrl.reset(_obs(problem, 1))
    ctrl.act(_obs(problem, 1))
    ctrl.act(_obs(problem, 2))
    assert len(solves) == 1
    popup = (
        np.vstack([sc.threat_centers_m, [[250.0, 300.0]]]),
        np.append(sc.keep_out_radii_m, 5.0 + sc.params.d_safe_m),
    )
    ctrl.act(_obs(problem, 3, threats=popup))
    assert len(solves) == 2 and len(solves[1].scenario.threats) == len(sc.threats) + 1


def test_mpc_warm_start_once_its_plan_is_used_up(tiny):
    """mpc_every == mpc_horizon: the re-solve at slot 1 + H finds no move left and warm
    starts from hovering at the plan's last power (it used to fail on an empty power)."""
    ctrl, solves, problem = _scripted_mpc(tiny, horizon=5, every=5)
    ctrl.reset(_obs(problem, 1))
    ctrl.act(_obs(problem, 1))
    ctrl.act(_obs(problem, 6))
    warm = solves[1].warm_start
    assert len(solves) == 2 and warm.n_slots == 5
    np.testing.assert_array_equal(warm.positions, np.broadcast_to(problem.start, (6, 2, 2)))
    np.testing.assert_array_equal(warm.tx_power_w, 0.05)


def test_pso_spreads_its_move_over_the_hold(tiny):
    from uavbench.baselines.pso import ReplanController

    settings = get_method("gpso").resolve_budget("quick")
    problem = ub.make_problem(tiny)
    commands = []
    for hold in (1, 3):
        ctrl = ReplanController(tiny, problem.n_uavs, settings, 0, optimise_power=False)
        ctrl.reset(_obs(problem, 1))
        commands.append(ctrl.act(_obs(problem, 4, effect=4 + hold - 1, hold=hold)))
    np.testing.assert_allclose(commands[1].air_velocity_mps, commands[0].air_velocity_mps / 3)
    assert np.abs(commands[0].air_velocity_mps).max() > 0


# --------------------------------------------------------------------------- runner


def _profile(tmp_path, experiments) -> str:
    path = tmp_path / "p.yaml"
    path.write_text(
        json.dumps({"name": "p", "budget": "quick", "seeds": [0], "experiments": experiments})
    )
    return str(path)


WIND = {"disturbances": {"wind": {"mean_mps": [3, 0]}}}


@pytest.mark.parametrize(
    "experiment, match",
    [
        (
            {
                "name": "a",
                "methods": [{"method": "hover", "controller": "track"}],
                "scenarios": ["tiny"],
            },
            "controller needs closed_loop",
        ),
        (
            {
                "name": "a",
                "methods": ["hover"],
                "scenarios": [{"scenario": "tiny", "overrides": WIND}],
            },
            "has disturbances",
        ),
        (
            {
                "name": "a",
                "closed_loop": True,
                "methods": [{"method": "hover", "controller": "replan"}],
                "scenarios": ["tiny"],
            },
            "no feedback form",
        ),
        (
            {
                "name": "a",
                "closed_loop": True,
                "methods": [{"method": "hover", "controller": "fly"}],
                "scenarios": ["tiny"],
            },
            "controller must be one of",
        ),
        (
            {
                "name": "a",
                "closed_loop": True,
                "methods": ["hover"],
                "scenarios": [{"scenario": "tiny", "level": "high"}],
            },
            "level must be a number",
        ),
    ],
)
def test_profile_errors(tmp_path, experiment, match):
    from uavbench.jobs import ProfileError, expand_jobs, load_profile, validate_jobs

    with pytest.raises(ProfileError, match=match):
        jobs, _ = expand_jobs(load_profile(_profile(tmp_path, [experiment])))
        validate_jobs(jobs)


def test_open_loop_job_hashes_are_unchanged():
    from uavbench.jobs import Job

    job = Job(
        experiment="main", method="loiter", label="loiter", scenario="paper", scenario_label="paper"
    )
    old = {
        k: v
        for k, v in dataclasses.asdict(job).items()
        if k not in ("controller", "disturbance", "level")
    }
    import hashlib

    want = hashlib.sha256(json.dumps(old, sort_keys=True, default=str).encode()).hexdigest()[:10]
    assert job.config_hash == want
    assert dataclasses.replace(job, controller="auto").config_hash != want


def test_closed_loop_runner_and_report(tmp_path, monkeypatch):
    """End to end: a sweep runs, a failing controller fails only its job, the report has a
    table per disturbance, the figure and the sentences."""
    from uavbench import closedloop
    from uavbench.cli import main

    experiment = {
        "name": "robustness",
        "closed_loop": True,
        "methods": [
            {"method": "hover", "controller": "replay"},
            {"method": "loiter", "label": "loiter-track", "controller": "track"},
        ],
        "scenarios": [
            {"scenario": "tiny", "label": "calm", "disturbance": "none", "level": 0},
            {
                "scenario": "tiny",
                "label": "wind-3",
                "disturbance": "wind",
                "level": 3,
                "overrides": WIND,
            },
        ],
    }
    out = tmp_path / "store"
    assert (
        main(
            [
                "run-all",
                "--profile",
                _profile(tmp_path, [experiment]),
                "--out",
                str(out),
                "--jobs",
                "1",
                "--no-progress",
            ]
        )
        == 0
    )
    report = (out / "REPORT.md").read_text()
    assert "## Closed loop" in report and "### wind" in report
    assert "**wind** at 3 m/s" in report
    assert (out / "figures" / "robustness.png").is_file()
    assert "robustness" in (out / "tables.tex").read_text()
    # a controller returning NaN fails its job with a recorded error; the rest go on
    real = closedloop.make_controller

    def broken(kind, spec, *args, **kwargs):
        ctrl = real(kind, spec, *args, **kwargs)
        if spec.name == "hover":
            ctrl.act = lambda obs: Command(np.full((2, 2), np.nan), np.ones(2))
        return ctrl

    monkeypatch.setattr(closedloop, "make_controller", broken)
    from uavbench.jobs import Job
    from uavbench.runner import run_job

    job = Job(
        experiment="x",
        method="hover",
        label="hover",
        scenario="tiny",
        scenario_label="tiny",
        controller="replay",
    )
    summary = run_job(job, tmp_path / "s2")
    assert summary["status"] == "failed"
    record = json.loads((tmp_path / "s2" / "runs" / job.dirname / "record.json").read_text())
    assert "ControllerError" in record["error"]
    ok = run_job(dataclasses.replace(job, method="loiter", label="loiter"), tmp_path / "s2")
    assert ok["status"] == "ok"


def test_evaluate_cli_scores_a_closed_loop_plan_in_its_world(tmp_path, capsys):
    """A closed-loop job's plan carries its world seed (the job's): ``evaluate`` scores it
    there unasked; a disagreeing --world-seed, or a plan without a seed and no flag, is a
    one-line error (exit 2)."""
    from uavbench.cli import main
    from uavbench.jobs import Job
    from uavbench.runner import run_job

    job = Job(
        experiment="x",
        method="loiter",
        label="loiter",
        scenario="tiny",
        scenario_label="w",
        overrides=WIND,
        controller="replay",
        seed=3,
    )
    assert run_job(job, tmp_path)["status"] == "ok"
    plan = tmp_path / "runs" / job.dirname / "plan.npz"
    assert ub.Plan.load(plan).world_seed == 3
    scen = tmp_path / "w.yaml"
    scen.write_text(
        (ub.scenario.SCENARIO_DIR / "tiny.yaml").read_text()
        + "disturbances: {wind: {mean_mps: [3, 0]}}\n"
    )
    record = json.loads((tmp_path / "runs" / job.dirname / "record.json").read_text())
    for flags in ([], ["--world-seed", "3"]):
        args = ["evaluate", str(plan), "--scenario", str(scen), "--force", "--json", *flags]
        assert main(args) == 0
        got = json.loads(capsys.readouterr().out)
        assert got["ee"] == record["metrics"]["ee"] and got["world_seed"] == 3
        assert math.isfinite(got["ee"])
    assert (
        main(["evaluate", str(plan), "--scenario", str(scen), "--force", "--world-seed", "4"]) == 2
    )
    err = capsys.readouterr().err
    assert "disagrees with the plan's world seed 3" in err and len(err.splitlines()) == 1
    bare = tmp_path / "bare.npz"
    loaded = ub.Plan.load(plan)
    ub.Plan(loaded.positions, loaded.tx_power_w).save(bare)
    assert main(["evaluate", str(bare), "--scenario", str(scen)]) == 2
    assert "--world-seed" in capsys.readouterr().err
    assert (
        main(["evaluate", str(bare), "--scenario", str(scen), "--world-seed", "3", "--json"]) == 0
    )
    assert json.loads(capsys.readouterr().out)["ee"] == record["metrics"]["ee"]


# --------------------------------------------------------------------------- environment

ALL = {
    "wind": {"mean_mps": [2, 0], "gust_sigma_mps": 1},
    "gps": {"sigma_m": 5},
    "mobility": {"speed_mps": 1.5},
    "activity": {"off_fraction": 0.2},
    "popup_threat": {"center": [250, 300], "radius_m": 10, "slot": 5},
}


@pytest.mark.parametrize("observation", ["own", "rich"])
def test_pettingzoo_api_with_disturbances(observation):
    pytest.importorskip("pettingzoo")
    from pettingzoo.test import parallel_api_test

    sc = ub.load_scenario("tiny", overrides={DIST: ALL})
    parallel_api_test(ub.parallel_env(sc, seed=0, observation=observation), num_cycles=1000)


def test_batched_env_drifts_with_the_wind_and_scores_in_its_world():
    from uavbench.env import BatchedUAVEnv

    sc = disturbed("tiny", wind={"mean_mps": [3, 0]})
    env = BatchedUAVEnv(sc, n_envs=3, seed=0)
    env.reset()
    start = env.pos.copy()
    zero = np.zeros((3, 2, 3))
    zero[..., 2] = 1.0
    for _ in range(sc.params.n_slots):
        _, _, _, info = env.step(zero)
    np.testing.assert_allclose(env.pos - start, np.broadcast_to([0.3 * 3 * 20, 0.0], (3, 2, 2)))
    np.testing.assert_allclose(info["speeds_mps"], 0.0, atol=1e-12)  # airspeed


def test_training_metrics_check_acceleration_on_the_air_moves():
    """UAVs that hold still in the air (speed 0) in a gusty wind accelerate over the ground
    but not by their own thrust: the training episode's metrics (metrics_from_steps with
    the episode's wind, as learners/train.py calls it) count no acceleration violation,
    as the evaluator does for the plan in its world; the ground moves alone would."""
    from uavbench.env import BatchedUAVEnv
    from uavbench.evaluator import metrics_from_steps, motion_metrics

    sc = ub.load_scenario(
        "tiny",
        overrides={
            DIST: {"wind": {"mean_mps": [1, 0], "gust_sigma_mps": 3}},
            "system": {"a_max_mps2": 1.0},
        },
    )
    env = BatchedUAVEnv(sc, n_envs=2, seed=0)
    env.reset()
    hold = np.zeros((2, 2, 3))
    hold[..., 2] = 1.0
    steps = [env.step(hold)[3]["slot_metrics"] for _ in range(sc.params.n_slots)]
    positions = env.positions_history.swapaxes(0, 1)
    assert env.wind_history.shape == (2, sc.params.n_slots, 2)
    met = metrics_from_steps(sc, steps, positions, env.wind_history)
    np.testing.assert_array_equal(met.accel_violations, [0, 0])
    np.testing.assert_allclose(met.max_accel_mps2, 0.0, atol=1e-9)
    ground = motion_metrics(sc, positions)
    assert (ground["accel_violations"] > 0).all()  # the gusts, read as the UAV's own
    one = motion_metrics(sc, positions[:1], env.wind_history[0])  # (T, 2): one plan
    np.testing.assert_array_equal(one["accel_violations"], [0])


def test_env_without_disturbances_is_unchanged(tiny):
    from uavbench.env import BatchedUAVEnv

    a, b = (
        BatchedUAVEnv(tiny, n_envs=2, seed=1, init="random"),
        BatchedUAVEnv(
            ub.load_scenario("tiny", overrides={DIST: {}}), n_envs=2, seed=1, init="random"
        ),
    )
    rng = np.random.default_rng(0)
    np.testing.assert_array_equal(a.reset(), b.reset())
    for _ in range(5):
        act = rng.uniform(size=(2, 2, 3))
        oa, ra, _, _ = a.step(act)
        ob, rb, _, _ = b.step(act)
        np.testing.assert_array_equal(oa, ob)
        np.testing.assert_array_equal(ra, rb)


def test_learner_acts_on_its_noisy_observation(tmp_path):
    sc = disturbed("tiny", gps={"sigma_m": 5})
    cfg = {"episodes": 2, "learning_starts": 10, "batch_size": 8, "progress": False}
    res = run_closed_loop("matd3", sc, seed=0, controller="replan", config=cfg, work_dir=tmp_path)
    assert res.stats["controller"] == "replan"
    assert res.stats["decision_flops"] > 0 and res.curves is not None
    calm = run_closed_loop(
        "matd3",
        ub.load_scenario("tiny"),
        seed=0,
        controller="replan",
        config=cfg,
        work_dir=tmp_path,
    )
    np.testing.assert_array_equal(res.plan.positions[0], calm.plan.positions[0])
    assert not np.array_equal(res.plan.positions, calm.plan.positions)  # the noise acts


def test_train_disturbances_change_the_policy_cache(tmp_path):
    from uavbench.learners.train import cache_key, training_problem

    cfg = get_method("matd3").resolve_budget(
        "quick", {"train_disturbances": {"gps": {"sigma_m": 3}}}
    )
    from uavbench.methods import make_problem

    problem = make_problem(ub.load_scenario("tiny"))
    train_sc, _ = training_problem(problem, cfg)
    assert train_sc.disturbances.gps.sigma_m == 3
    plain = get_method("matd3").resolve_budget("quick")
    assert cache_key("matd3", train_sc, 2, cfg, 0) != cache_key(
        "matd3", problem.scenario, 2, plain, 0
    )


@pytest.mark.parametrize("method", ["nlp", "sca"])
def test_mpc_re_solves_before_the_plan_runs_out(method):
    with pytest.raises(ValueError, match="mpc_every"):
        get_method(method).resolve_budget("quick", {"mpc_every": 30, "mpc_horizon": 20})


def _loop_record(label, method, dist, level, ee, seed=0):
    from uavbench import store

    job = {
        "experiment": "robustness",
        "label": label,
        "method": method,
        "controller": "replay",
        "disturbance": dist,
        "level": level,
        "seed": seed,
    }
    metrics = {"ee": ee, "feasible": True, "safety_violation_pct": 0.0}
    return store.Record(
        job=job, key=f"{label}/{dist}/{level}", config_hash="h", status="ok", metrics=metrics
    )


def test_robustness_sentences_take_the_slowest_processor_and_name_ties():
    """The compute level is a rate (FLOP/s): its strongest level is the lowest. Methods
    tied on EE retained are all named."""
    from uavbench.report import robustness

    records = []
    for label, method in (("hover", "hover"), ("gpso", "gpso")):
        records.append(_loop_record(label, method, "none", 0, 4.0e6))
        records.append(_loop_record(label, method, "compute", 1.28e12, 4.0e6))
        records.append(_loop_record(label, method, "compute", 9.6e8, 4.0e6))
    jetson, stm32 = robustness.sentences(records)  # mildest first: the fastest processor
    assert jetson.startswith("**compute** at 1.28e+12 FLOP/s")
    assert stm32.startswith("**compute** at 9.6e+08 FLOP/s")
    assert "most EE retained: gpso (PSO) = hover (heuristic), 100 %" in stm32


def test_robustness_statistics_rest_on_feasible_runs_and_name_every_tie():
    """EE retained pairs only seeds with a feasible calm run; the best MARL's EE is that of
    its feasible runs; a receding-horizon solver is its own family; tied fewest-unsafe
    methods are all named; the compute table's calm row is "calm", not 0 FLOP/s."""
    from uavbench.report import robustness

    def rec(label, method, dist, level, ee, seed, feasible=True, unsafe=0.0, controller="replay"):
        r = _loop_record(label, method, dist, level, ee, seed)
        r.job["controller"] = controller
        r.metrics.update(feasible=feasible, safety_violation_pct=unsafe, coverage=1.0)
        r.metrics.update(rate_violation_pct=0.0)
        return r

    records = [
        rec("matd3", "matd3", "none", 0, 4.0e6, 0),
        rec("matd3", "matd3", "none", 0, 8.0e6, 1, False),
        rec("matd3", "matd3", "wind", 6, 3.0e6, 0),
        rec("matd3", "matd3", "wind", 6, 9.0e6, 1, False, 1.0),
        rec("nlp-mpc", "nlp", "none", 0, 5.0e6, 0, controller="replan"),
        rec("nlp-mpc", "nlp", "wind", 6, 5.0e6, 0, False, 0.5, controller="replan"),
    ]
    table = robustness.disturbance_tables(records)["wind"]
    row = table[(table.method == "matd3") & (table.level == "6")].iloc[0]
    assert row["EE retained (%)"] == "75 (1 pairs)"  # seed 1's calm run is infeasible
    (sentence,) = robustness.sentences(records)
    assert "fewest unsafe slots: matd3 = nlp-mpc (0.5 %)" in sentence
    assert "best MARL: matd3, 3 Mbit/J of its feasible runs (1/2 runs feasible" in sentence
    assert robustness.loop_family(records[4]) == "receding-horizon solver"
    compute = [
        rec("gpso", "gpso", "none", 0, 4.0e6, 0),
        rec("gpso", "gpso", "compute", 9.6e8, 4.0e6, 0),
    ]
    levels = robustness.disturbance_tables(compute)["compute"]["level"].tolist()
    assert levels == ["calm", "9.6e+08"]


def test_a_crashed_run_is_no_feasible_run_in_the_robustness_sentences():
    """A method with one finished, feasible run and one crashed job at a level used to be
    'feasible in every run' there; the crash now counts against it, by name. A level
    where every job of a method crashed is still described."""
    from uavbench import store
    from uavbench.report import robustness

    def crashed(label, method, dist, level, seed):
        ok = _loop_record(label, method, dist, level, 0.0, seed)
        return store.Record(
            job=ok.job, key=ok.key, config_hash="h", status="failed", error="RuntimeError: x"
        )

    records = [
        _loop_record("gpso", "gpso", "none", 0, 4.0e6),
        _loop_record("gpso", "gpso", "wind", 6, 4.0e6),
        crashed("gpso", "gpso", "wind", 6, 1),
        _loop_record("hover", "hover", "none", 0, 3.0e6),
        _loop_record("hover", "hover", "wind", 6, 3.0e6),
        crashed("matd3", "matd3", "wind", 6, 0),
    ]
    (sentence,) = robustness.sentences(records)
    assert "highest EE with every run feasible: hover (heuristic), 3 Mbit/J" in sentence
    assert "not feasible in every run: gpso (1 crashed), matd3 (1 crashed)." in sentence
    assert "best MARL" not in sentence  # its only job crashed: no EE to give
    (only_crashes,) = robustness.sentences([crashed("gpso", "gpso", "gps", 5, 0)])
    assert only_crashes == (
        "**gps** at 5 m: no run finished; not feasible in every run: gpso (1 crashed)."
    )
    for r in records:
        r.metrics.update(coverage=1.0, rate_violation_pct=0.0)
    table = robustness.disturbance_tables(records)["wind"]
    assert table[table.method == "gpso"]["feasible"].tolist() == ["1/1", "1/1"]  # as main's


def test_mpc_records_a_solve_that_kept_its_warm_start(tiny):
    stats = {"status": "Maximum_Iterations_Exceeded", "chosen": "warm_start"}
    ctrl, _, problem = _scripted_mpc(tiny, stats=stats)
    ctrl.reset(_obs(problem, 1))
    ctrl.act(_obs(problem, 1))
    assert ctrl.statuses == ["Maximum_Iterations_Exceeded (kept its warm start)"]
