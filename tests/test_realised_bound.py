"""The realised-world bound (SPEC 11, uavbench/realised_bound.py) is an upper bound on
the EE of every feasible plan flown in its world: brute force over each slot's reach
discs, the rollouts of every closed-loop controller and a few offline plans stay below
it; a static world gives the reachable bound; identical slots group; the trappable
discs are those the evaluator can excuse; a world that could excuse a rate violation is
refused; and a planted bug (reach discs half as large) is caught by the brute force.

The worlds are tiny (1-2 UAVs, 6 users, 3-5 slots of 2 s at 100 m, so a slot's reach
disc is 20 m per slot and the EE feels it) and the bound coarse, so the file runs in
seconds."""

from __future__ import annotations

import itertools
from dataclasses import replace

import numpy as np
import pytest

import uavbench as ub
from uavbench import realised_bound as rb
from uavbench.bounds import covers, ee_upper_bounds, slot_groups
from uavbench.channel import channel_gain, rate_bps
from uavbench.closedloop import run_closed_loop
from uavbench.energy import min_power_speed_mps
from uavbench.evaluator import score_slots, unavoidable_threat_pairs
from uavbench.methods import make_problem
from uavbench.plan import Plan
from uavbench.scenario import build_scenario, with_disturbances
from uavbench.sim import make_world, static_world
from uavbench.slot_relaxation import BoundSettings
from uavbench.trajectories import hover_plan, loiter_plan

REACH_RADII_M = rb.reach_radii_m
"""The module's own reach radii, kept before any test patches them (the brute force
always reads these)."""
COARSE = BoundSettings(slot_group=1, power_points=4, max_boxes=100, class_ratio=4.0)
"""About 0.5 s a bound with two UAVs and 3 slots; measured 0.7 to 1.7 % above the
brute force's best slot EE."""
RTOL = 1e-9
TINY = ub.load_scenario("tiny")
HOTSPOTS = [
    {"center": [300, 300], "std_m": 25, "count": 3},
    {"center": [700, 700], "std_m": 25, "count": 3},
]
"""Two hotspots of three users each (the TAKM start is near each hotspot's centre)."""


def small(dist=None, *, slots=3, uavs=2, threats=(), system=None, hotspots=None):
    """tiny cut down: ``hotspots`` (default :data:`HOTSPOTS`), ``uavs`` UAVs, ``slots``
    slots of 2 s (20 m of reach per slot) at 100 m altitude, ``threats`` and the
    ``disturbances:`` section ``dist``."""
    raw = {
        **TINY.config,
        "name": "realised-small",
        "altitude_m": 100,
        "users": {"hotspots": hotspots or HOTSPOTS, "trapped": {"count": 0}},
        "threats": [dict(t) for t in threats],
        "uavs": {"count": uavs, "launch": [[0, 0], [1000, 1000]][:uavs]},
        "episode": {"slots": slots, "slot_s": 2.0},
    }
    if system:
        raw["system"] = system
    if dist:
        raw["disturbances"] = dist
    return build_scenario(raw)


BASE_START = make_problem(small()).start
"""The deployment's start of :func:`small` with two UAVs (disturbances do not move it)."""


# --------------------------------------------------------------------------- brute force


def disc_grid(centre, radius: float, n: int = 9, ring: int = 16) -> np.ndarray:
    """(P, 2) points of the disc of ``radius`` around ``centre``: an n x n grid inside
    it and ``ring`` points on its edge (a hair inside, against rounding)."""
    xs = np.linspace(-radius, radius, n)
    inner = np.array([(x, y) for x in xs for y in xs if x * x + y * y <= radius * radius])
    a = np.linspace(0.0, 2.0 * np.pi, ring, endpoint=False)
    edge = radius * np.c_[np.cos(a), np.sin(a)]
    return np.asarray(centre) + np.vstack([inner, edge]) * (1.0 - 1e-9)


def slot_configs(start, alive, radius: float, powers) -> tuple[np.ndarray, np.ndarray]:
    """Every (positions (N, M, 2), powers (N, M)) of the grid: an alive UAV anywhere on
    :func:`disc_grid` around its start at any of ``powers``; a failed one at its start,
    silent (it counts nowhere)."""
    pts = [
        disc_grid(c, radius) if a else np.asarray(c)[None]
        for c, a in zip(start, alive, strict=True)
    ]
    pws = [np.asarray(powers) if a else np.zeros(1) for a in alive]
    pi = np.array(list(itertools.product(*[range(len(x)) for x in pts])))
    wi = np.array(list(itertools.product(*[range(len(x)) for x in pws])))
    pos = np.stack([pts[m][pi[:, m]] for m in range(len(start))], axis=1)
    pw = np.stack([pws[m][wi[:, m]] for m in range(len(start))], axis=1)
    return np.repeat(pos, len(pw), axis=0), np.tile(pw, (len(pos), 1))


def best_slot_ee(scenario, start, world, t: int, radius: float, floor_w: float) -> float:
    """The largest EE of slot t over :func:`slot_configs` that serves every active user
    at R_min with no safety violation (separated, inside the area, outside every
    keep-out in force), flown at the least propulsion (airspeed v*, against the wind);
    -inf when none does."""
    p = scenario.params
    alive = np.ones(len(start), bool) if world.alive_uavs is None else world.alive_uavs[t - 1]
    powers = np.linspace(floor_w, p.p_max_w, 5)
    pos, pw = slot_configs(start, alive, radius, powers)
    wind = np.zeros(2) if world.wind_mps is None else world.wind_mps[t - 1]
    prev = pos - (wind + [min_power_speed_mps(p), 0.0]) * p.slot_s
    s = score_slots(scenario, pos, prev, pw, world.slots(np.full(len(pos), t - 1)))
    ok = ~s.safety & (s.n_covered == s.n_active) & (s.speed_violations == 0)
    return float(s.ee[ok].max()) if ok.any() else -np.inf


def brute_force(scenario, start, world, floor_frac: float = 0.125) -> np.ndarray:
    """(T,) :func:`best_slot_ee` of every slot, each over its own reach disc."""
    radii = REACH_RADII_M(scenario, world)
    floor_w = floor_frac * scenario.params.p_max_w
    return np.array(
        [
            best_slot_ee(scenario, start, world, t, radii[t], floor_w)
            for t in range(1, world.n_slots + 1)
        ]
    )


def used_per_slot(bound) -> np.ndarray:
    """(T,) the slot bound each slot's group used."""
    out = []
    for g in bound.details["groups"]:
        a, b = g["slots"]
        out += [g["used"]] * (b - a + 1)
    return np.array(out)


def check_bound(scenario, start, world, bound) -> np.ndarray:
    """Assert that every slot's brute-force best is at most its group's slot bound and
    their mean at most the bound (each times 1 + 1e-9); the brute-force bests (T,)."""
    best = brute_force(scenario, start, world)
    assert np.isfinite(best).all(), f"a slot with no feasible grid point: {best}"
    slot = used_per_slot(bound)
    assert (best <= slot * (1.0 + RTOL)).all(), f"slot bests {best} above {slot}"
    assert best.mean() <= bound.value * (1.0 + RTOL), (best.mean(), bound.value)
    return best


def popup_over_start(radius_m: float = 25.0, slot: int = 2) -> dict:
    """A pop-up threat centred on UAV 0's start (keep-out ``radius_m`` + 10 m)."""
    centre = [float(x) for x in np.round(BASE_START[0], 3)]
    return {"popup_threat": {"center": centre, "radius_m": radius_m, "slot": slot}}


def growing_over_a_user() -> dict:
    """A zone from slot 2 over the hotspot-0 user nearest 35 m east of UAV 0's start,
    growing at 10 m/s (keep-out 15, 35, 55 m in slots 2-4): never trapping UAV 0 (35 m
    away, 20 m a slot), it cuts into its reach disc."""
    users = small().users[:3]
    user = users[np.argmin(np.linalg.norm(users - (BASE_START[0] + [35.0, 0.0]), axis=1))]
    centre = [float(x) for x in user]
    return {"moving_threat": {"center": centre, "radius_m": 5.0, "slot": 2, "growth_mps": 10.0}}


CASES = {
    "drift": lambda: small({"drift": [{"hotspot": 0, "route": [[400, 300]], "speed_mps": 20.0}]}),
    "burst": lambda: small(
        {"bursts": [{"slot": 2, "hotspot": 1, "share": 0.5, "arrive": True}]}, slots=4
    ),
    "growing-threat": lambda: small(growing_over_a_user(), slots=4),
    "popup": lambda: small(popup_over_start()),
    "failure": lambda: small({"failure": {"uav": 1, "slot": 2}}),
    "idle-slot": lambda: small(
        {
            "bursts": [
                {"slot": 2, "hotspot": 0, "share": 1.0, "arrive": False},
                {"slot": 3, "hotspot": 1, "share": 1.0, "arrive": True},
            ]
        }
    ),
    "wind": lambda: small({"wind": {"mean_mps": [3.0, 1.0], "gust_sigma_mps": 1.0}}),
    "one-uav": lambda: small(
        {"drift": [{"hotspot": 0, "route": [[900, 300]], "speed_mps": 20.0}]},
        uavs=1,
        hotspots=HOTSPOTS[:1],
    ),
}
GROUPED = {"burst": 4, "idle-slot": 3}
"""Cases bounded with that ``slot_group`` (the others one slot a group), so that groups of
identical slots are checked too (burst: slots 2-4 are one group). A group takes a later
group's smaller bound where their users and fleet agree (wind, and the static world of
:func:`test_a_static_world_gives_the_reachable_bound`)."""


def case_world(name: str):
    """(scenario, problem, world of seed 0, settings) of brute-force case ``name``."""
    sc = CASES[name]()
    problem = make_problem(sc)
    st = replace(COARSE, slot_group=GROUPED.get(name, 1))
    return sc, problem, make_world(sc, problem.n_uavs, 0), st


@pytest.mark.parametrize("name", sorted(CASES))
def test_the_bound_is_above_the_brute_force_best_of_every_slot(name):
    sc, problem, world, st = case_world(name)
    bound = rb.realised_bound(sc, problem.deployment, world, st)
    assert bound.kind == "realised" and np.isfinite(bound.value)
    best = check_bound(sc, problem.start, world, bound)
    if name == "idle-slot":  # slot 2 has nobody: EE 0, and its bound 0
        assert best[1] == 0.0 and used_per_slot(bound)[1] == 0.0
        assert world.active[1].sum() == 0 and world.active[[0, 2]].sum(axis=1).min() > 0


def test_each_brute_force_world_has_its_feature():
    """The cases exercise what they are named for (so a pass is not vacuous)."""
    worlds = {name: case_world(name) for name in ("drift", "burst", "failure", "wind")}
    _, _, w, _ = worlds["drift"]
    assert not np.array_equal(w.users_m[0], w.users_m[-1])
    _, _, w, _ = worlds["burst"]
    assert w.active.sum(axis=1).tolist() == [4, 6, 6, 6]
    _, _, w, _ = worlds["failure"]
    assert w.alive_uavs.tolist() == [[True, True], [True, False], [True, False]]
    _, _, w, _ = worlds["wind"]
    assert np.linalg.norm(w.wind_mps, axis=1).min() > 1.0
    sc, problem, w, _ = case_world("growing-threat")
    radii = REACH_RADII_M(sc, w)
    cut = [
        rb.seen_at(sw, problem.start, radii[t])
        for t, sw in enumerate(rb.slot_worlds(sc, problem.start, w), start=1)
    ]
    assert [len(c[2]) for c in cut] == [0, 1, 1, 1]  # the zone meets UAV 0's disc from slot 2
    sc, problem, w, _ = case_world("popup")
    trap = rb.trappable_discs(sc, problem.start, w)[:, -1]
    assert trap.tolist() == [False, True, False]  # dropped in slot 2, a constraint in 3


# --------------------------------------------------------------------------- rollouts


MPC = {"mpc_horizon": 3, "mpc_every": 2}
RUNS = [
    ("loiter", "replay", None),
    ("loiter", "track", None),
    ("hover", "replay", None),
    ("gpso", "replan", None),
    ("sca", "replan", MPC),
    ("nlp", "replan", MPC),
]
"""(method, controller, config) of the closed-loop runs, at the quick budget."""
DYNAMIC = {
    "drift-threat-burst": (
        {
            "drift": [{"hotspot": 0, "route": [[400, 300]], "speed_mps": 5.0}],
            "moving_threat": {
                "center": [600, 760],
                "radius_m": 10,
                "slot": 2,
                "velocity_mps": [5, 0],
            },
            "bursts": [{"slot": 3, "hotspot": 1, "share": 0.5, "arrive": True}],
        },
        0,
    ),
    "popup-wind": ({**popup_over_start(), "wind": {"mean_mps": [2.0, 0.0]}}, 1),
}
"""Two dynamic worlds of 5 slots, each (disturbances, world seed)."""


def straight_exit(problem, world) -> Plan:
    """Every UAV holds its ground position at P_max (flying against the wind); from the
    pop-up's slot on UAV 0 flies due east at V_max airspeed (an exit whose first slots
    inside the zone are excused)."""
    p = problem.scenario.params
    t_count, m = p.n_slots, problem.n_uavs
    moves = np.zeros((t_count, m, 2))  # ground moves
    e = int(world.threat_from_slot[-1])
    moves[e - 1 :, 0, 0] = p.max_step_m
    if world.wind_mps is not None:  # the air velocity (V_max, 0) plus the wind
        moves[e - 1 :, 0] += world.wind_mps[e - 1 :] * p.slot_s
    pos = problem.start + np.concatenate([np.zeros((1, m, 2)), np.cumsum(moves, axis=0)])
    return Plan(pos, np.full((t_count, m), p.p_max_w))


def offline_plans(problem, world) -> dict:
    plans = {"loiter_plan": loiter_plan(problem)[0], "hover_plan": hover_plan(problem)}
    if problem.scenario.disturbances.popup_threat is not None:
        plans["straight_exit"] = straight_exit(problem, world)
    return plans


def covered_runs(sc, problem, seed: int, world, bound) -> tuple[dict, dict]:
    """Every shipped closed-loop run (``RUNS``) and offline plan flown in ``world``, and
    the EE of those ``bound`` covers, each checked to be below it."""
    plans = {f"{m}/{c}": run_closed_loop(m, sc, seed, c, config=cfg).plan for m, c, cfg in RUNS}
    plans.update(offline_plans(problem, world))
    covered = {}
    for label, plan in plans.items():
        met = ub.evaluate(sc, plan, world)
        if covers(bound, plan, met):
            covered[label] = met.ee
            assert met.ee <= bound.value * (1.0 + RTOL), (label, met.ee, bound.value)
    return plans, covered


@pytest.mark.parametrize("name", sorted(DYNAMIC))
def test_every_covered_run_and_plan_is_below_the_bound(name):
    dist, seed = DYNAMIC[name]
    sc = small(dist, slots=5)
    problem = make_problem(sc)
    world = make_world(sc, problem.n_uavs, seed)
    st = replace(COARSE, slot_group=2)
    bound = rb.realised_bound(sc, problem.deployment, world, st)
    plans, covered = covered_runs(sc, problem, seed, world, bound)
    # measured: in drift-threat-burst all 8 runs and plans are covered; in popup-wind the
    # zone over UAV 0 makes those that stay (hover, loiter, replay, track) infeasible and
    # the three replanners and the straight exit are covered
    assert len(covered) >= 3, sorted(set(plans) - set(covered))
    if "straight_exit" in plans:  # a feasible plan inside an excused zone is covered too
        met = ub.evaluate(sc, plans["straight_exit"], world)
        assert met.unavoidable_slots > 0 and "straight_exit" in covered


def test_a_feasible_closed_loop_run_of_a_failure_world_is_covered():
    sc = small({"failure": {"uav": 1, "slot": 2}})
    problem = make_problem(sc)
    world = make_world(sc, problem.n_uavs, 0)
    bound = rb.realised_bound(sc, problem.deployment, world, COARSE)
    plan = run_closed_loop("loiter", sc, 0, "replay").plan
    met = ub.evaluate(sc, plan, world)
    assert met.feasible and met.ee <= bound.value
    assert not covers(bound, plan, met)  # the failed UAV's 0 W is below the floor ...
    assert covers(bound, plan, met, world)  # ... but it is down: only live UAVs count


# --------------------------------------------------------------------------- invariants


@pytest.mark.parametrize("dist", [None, {"gps": {"sigma_m": 3.0}}], ids=["calm", "gps-only"])
def test_a_static_world_gives_the_reachable_bound(dist):
    """The same groups (a static world's slots are all identical, so greedy groups of
    ``slot_group`` are the reachable bound's), the same discs (radius R_t: the reachable
    bound multiplies, the realised one sums slot by slot, equal to rounding), the same
    inheritance (every later group's relaxation holds in a static world), and discs far
    from every UAV left out, which changes no cell (the second threat): the same value to
    1e-9 (measured: identical)."""
    threats = [{"center": [340, 250], "radius_m": 20}, {"center": [100, 900], "radius_m": 30}]
    sc = small(dist, slots=5, threats=threats)
    problem = make_problem(sc)
    world = make_world(sc, problem.n_uavs, 4)
    assert world.is_static
    st = replace(COARSE, slot_group=2)
    realised = rb.realised_bound(sc, problem.deployment, world, st)
    reach = ee_upper_bounds(sc, problem.deployment, st)["reachable"]
    assert [g["slots"] for g in realised.details["groups"]] == [[1, 2], [3, 4], [5, 5]]
    assert [g["slots"] for g in reach.details["groups"]] == [[1, 2], [3, 4], [5, 5]]
    np.testing.assert_allclose(
        [g["radius_m"] for g in realised.details["groups"]],
        [g["radius_m"] for g in reach.details["groups"]],
        rtol=1e-12,
    )
    assert realised.value == pytest.approx(reach.value, rel=1e-9)


def test_identical_slots_group_and_a_change_of_users_splits():
    sc = small(slots=5)
    worlds = rb.slot_worlds(sc, BASE_START, static_world(sc, 2))
    for g in range(1, 7):
        st = BoundSettings(slot_group=g)
        assert rb.slot_groups_of(worlds, g) == slot_groups(5, st), g
    drift = small({"drift": [{"hotspot": 0, "route": [[400, 300]], "speed_mps": 5.0}]}, slots=5)
    moving = rb.slot_worlds(drift, BASE_START, make_world(drift, 2, 0))
    assert rb.slot_groups_of(moving, 10) == [(1, 5)]  # moving users are boxes, not splits
    burst = small({"bursts": [{"slot": 3, "hotspot": 1, "share": 0.5, "arrive": True}]}, slots=5)
    arrivals = rb.slot_worlds(burst, BASE_START, make_world(burst, 2, 0))
    assert rb.slot_groups_of(arrivals, 10) == [(1, 2), (3, 5)]
    assert rb.slot_groups_of(arrivals, 2) == [(1, 2), (3, 4), (5, 5)]


def test_a_popup_over_a_start_is_trappable_while_a_straight_exit_is_inside():
    """Keep-out 45 + 10 = 55 m, 20 m of reach a slot, the pop-up at slot e = 3. A UAV
    that can be at the centre by slot 2 (it starts there, or 30 m off: R_2 = 40 m) is
    trappable while a straight exit from the centre is inside, slots 3 and 4 (20, 40 m <
    55 m; 60 m is out); from 60 m off (at least 20 m away at slot 2) in slot 3 only
    (40 m < 55 m); never before the pop-up or after the exit; from 200 m off never."""
    sc = small(popup_over_start(radius_m=45.0, slot=3), slots=6)
    world = make_world(sc, 2, 0)
    centre = world.threat_centers_m[-1]
    assert world.keep_out_m[-1] == 55.0 and sc.params.max_step_m == 20.0
    cases = [(0.0, [True, True]), (30.0, [True, True]), (60.0, [True, False]), (200.0, [])]
    for offset, exit_slots in cases:
        start = np.array([centre + [offset, 0.0], [900.0, 900.0]])
        trap = rb.trappable_discs(sc, start, world)[:, -1]
        expected = [False, False, *exit_slots] + [False] * (4 - len(exit_slots))
        assert trap.tolist() == expected, offset


def excused_pairs_are_trappable(scenario, start, world, plans) -> None:
    """Assert that every (slot, disc) where the evaluator excuses a plan's UAV inside a
    zone is a trappable disc of the bound (else the bound could miss a feasible plan)."""
    trap = rb.trappable_discs(scenario, start, world)  # (T, N')
    for plan in plans:
        inside, trapped = unavoidable_threat_pairs(
            scenario, plan.positions[None], world, world.wind_mps
        )
        excused = (inside & trapped)[0].any(axis=1)  # (T, N')
        assert not (excused & ~trap).any(), np.argwhere(excused & ~trap)


def exit_plans(problem, world) -> list:
    """The straight exit and hover, from the start and from 10 m west of it."""
    exit_, hover = straight_exit(problem, world), hover_plan(problem)
    shifted = []
    for plan in (exit_, hover):
        pos = plan.positions - [10.0, 0.0]
        pos[0] = problem.start  # 10 m west in slot 1
        shifted.append(Plan(pos, plan.tx_power_w))
    return [exit_, hover, *shifted]


@pytest.mark.parametrize("wind", [None, {"mean_mps": [2.0, -1.0], "gust_sigma_mps": 1.0}])
def test_the_evaluator_excuses_only_trappable_discs(wind):
    dist = {**popup_over_start(radius_m=25.0, slot=3), **({"wind": wind} if wind else {})}
    sc = small(dist, slots=6)
    problem = make_problem(sc)
    world = make_world(sc, 2, 0)
    plans = exit_plans(problem, world)
    assert ub.evaluate(sc, plans[0], world).unavoidable_slots == 1  # excused at slot 3
    excused_pairs_are_trappable(sc, problem.start, world, plans)


def test_a_planted_trappable_bug_is_caught(monkeypatch):
    sc = small(popup_over_start(radius_m=25.0, slot=3), slots=6)
    problem = make_problem(sc)
    world = make_world(sc, 2, 0)

    def nothing(scenario, start, w):
        return np.zeros((w.n_slots, len(w.keep_out_m)), dtype=bool)

    monkeypatch.setattr(rb, "trappable_discs", nothing)
    with pytest.raises(AssertionError):
        excused_pairs_are_trappable(sc, problem.start, world, exit_plans(problem, world))


def demanding(hotspots=None):
    """Two UAVs, UAV 1 down from slot 2, and an R_min that one UAV gives alone (whole
    band, P_max) only within 150 m horizontally: the service radius is 150 m."""
    p = small().params
    r_min = float(rate_bps(channel_gain(150.0, p), p.p_max_w, p.bandwidth_hz, p))
    dist = {"failure": {"uav": 1, "slot": 2}}
    return small(dist, system={"r_min_bps": r_min}, hotspots=hotspots)


def test_a_world_that_could_excuse_a_rate_violation_is_refused():
    sc = demanding()  # hotspot 1 is about 560 m from UAV 0's start
    problem = make_problem(sc)
    world = make_world(sc, 2, 0)
    with pytest.raises(ValueError, match="out of every surviving UAV's reach"):
        rb.check_no_excusable_users(sc, problem.start, world)
    with pytest.raises(ValueError, match="realised-world"):
        rb.realised_bound(sc, problem.deployment, world, COARSE)
    near = [HOTSPOTS[0], {"center": [400, 300], "std_m": 5, "count": 3}]  # 100 m apart
    sc = demanding(near)
    rb.check_no_excusable_users(sc, make_problem(sc).start, make_world(sc, 2, 0))
    failing = small({"failure": {"uav": 1, "slot": 2}})  # service radius 405 km
    rb.check_no_excusable_users(failing, BASE_START, make_world(failing, 2, 0))
    tiny = with_disturbances(TINY, {"failure": {"uav": 0, "slot": 10}})
    rb.check_no_excusable_users(tiny, make_problem(tiny).start, make_world(tiny, 2, 0))


def test_a_world_of_another_length_is_refused():
    sc = small(slots=4)
    with pytest.raises(ValueError, match="the world has 3 slots, the scenario 4"):
        rb.realised_bound(sc, make_problem(sc).deployment, static_world(small(), 2), COARSE)


def test_the_bound_is_deterministic_and_the_same_with_two_workers():
    sc, problem, world, st = case_world("drift")
    one = rb.realised_bound(sc, problem.deployment, world, st)
    again = rb.realised_bound(sc, problem.deployment, world, st)
    two = rb.realised_bound(sc, problem.deployment, world, st, n_workers=2)
    assert one.value == again.value == two.value
    assert [g["used"] for g in one.details["groups"]] == [g["used"] for g in two.details["groups"]]
    assert one.details["world_digest"] == rb.world_digest(make_world(sc, problem.n_uavs, 0))


# --------------------------------------------------------------------------- planted bug


def test_reach_discs_half_as_large_are_caught_by_the_brute_force(monkeypatch):
    """With the UAV's users drifting away at 20 m/s (it flies 10), its best EE is at the
    edge of each reach disc; a bound over discs half as large falls below the brute force
    (measured: the sabotaged bound is 2 % below it, 5 % in slot 3, the true one 1 % above)."""
    sc, problem, world, st = case_world("one-uav")
    honest = rb.realised_bound(sc, problem.deployment, world, st)
    check_bound(sc, problem.start, world, honest)
    monkeypatch.setattr(rb, "reach_radii_m", lambda s, w: REACH_RADII_M(s, w) / 2)
    sabotaged = rb.realised_bound(sc, problem.deployment, world, st)
    assert sabotaged.value < honest.value
    with pytest.raises(AssertionError):
        check_bound(sc, problem.start, world, sabotaged)


def test_the_bound_command_gives_a_changing_world_its_realised_bound(tmp_path, capsys):
    """`bound` on a scenario whose world changes prints the realised bound (`--coarse`:
    the pool's settings); a world that depends on the seed needs `--world-seed`, and a
    static world refuses one, each in one line."""
    import yaml

    from uavbench.cli import main

    base = {**TINY.config, "episode": {"slots": 3, "slot_s": 2.0}}
    path = tmp_path / "popup.yaml"
    popup = {"popup_threat": {"center": [60, 60], "radius_m": 10, "slot": 2}}
    path.write_text(yaml.safe_dump({**base, "disturbances": popup}))
    assert main(["bound", str(path), "--coarse", "--jobs", "1"]) == 0
    out = capsys.readouterr().out
    assert "realised" in out and "reachable" not in out
    windy = tmp_path / "windy.yaml"
    wind = {"wind": {"mean_mps": [2.0, 0.0], "gust_sigma_mps": 0.5}}
    windy.write_text(yaml.safe_dump({**base, "disturbances": wind}))
    assert main(["bound", str(windy), "--coarse", "--jobs", "1"]) == 2
    assert "depends on the seed" in capsys.readouterr().err
    assert main(["bound", str(windy), "--coarse", "--jobs", "1", "--world-seed", "3"]) == 0
    assert "realised" in capsys.readouterr().out
    calm = tmp_path / "calm.yaml"
    calm.write_text(yaml.safe_dump(base))
    assert main(["bound", str(calm), "--coarse", "--world-seed", "1"]) == 2
    assert "has one world" in capsys.readouterr().err
