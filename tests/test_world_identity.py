"""An episode scores in the world it flew (SPEC 10): the environment reports its world
seed (reset info, ``env.plan()``), ``ub.evaluate`` and ``python -m uavbench evaluate``
score a plan there, and a disturbed scenario without a world is refused, never scored
in the calm world.

The scenario is ``tiny`` (20 slots of 0.3 s, V_max 10 m/s: at most 3 m per slot) with
wind and walking users, and a pop-up threat of radius 100 m (keep-out 110 m) centred on
UAV 0's TAKM start from slot 5. Wind (3 m/s) and the UAV's own moves take it at most
20 x (3 + 0.9) m = 78 m plus gusts from its start, so by hand it is inside the pop-up's
keep-out in every slot 5..20: 16 threat slots. The scenario's own keep-out disc is 138 m
and 91 m from the two starts, farther than either UAV gets against the wind (UAV 1 at
most 20 x (3 - 0.9) m = 42 m plus gusts), so the calm world has none.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import uavbench as ub
from uavbench.cli import main
from uavbench.env import BatchedUAVEnv
from uavbench.evaluator import metrics_from_steps
from uavbench.sim import make_world, static_world

pytest.importorskip("pettingzoo")

T, POPUP_SLOT = 20, 5
THREAT_SLOTS = T - POPUP_SLOT + 1  # by hand: slots 5..20


def _disturbances(start) -> str:
    x, y = (float(v) for v in start)
    return (
        "disturbances:\n"
        "  wind: {mean_mps: [3, 0], gust_sigma_mps: 0.5}\n"
        "  mobility: {speed_mps: 1.5}\n"
        f"  popup_threat: {{center: [{x}, {y}], radius_m: 100, slot: {POPUP_SLOT}}}\n"
    )


@pytest.fixture
def windy(tmp_path, tiny):
    """(scenario, its YAML path): tiny with wind, walking users and the pop-up threat."""
    path = tmp_path / "windy.yaml"
    text = (ub.scenario.SCENARIO_DIR / "tiny.yaml").read_text()
    path.write_text(text + _disturbances(ub.deploy(tiny).start[0]))
    return ub.load_scenario(str(path)), path


def _fly(env, seed: int, actions_seed: int = 0):
    """An outside learner's loop: reset with a seed, random actions to the end. Returns the
    reset infos and the episode's own EE (mean of the slots' info ee) and threat slots."""
    _, infos = env.reset(seed=seed)
    rng = np.random.default_rng(actions_seed)
    ees, threat = [], 0
    while env.agents:
        actions = {a: rng.uniform(size=3).astype(np.float32) for a in env.agents}
        info = env.step(actions)[4]["uav_0"]
        ees.append(info["ee"])
        threat += int(info["threat"])
    return infos, float(np.mean(ees)), threat


def test_outside_loop_scores_in_the_flown_world(windy):
    sc, _ = windy
    env = ub.parallel_env(sc, seed=11)
    infos, ee, threat = _fly(env, seed=7)
    seeds = {info["world_seed"] for info in infos.values()}
    plan = env.plan()
    assert seeds == {plan.world_seed} and isinstance(plan.world_seed, int)
    met = ub.evaluate(sc, plan)
    assert met.ee == ee and met.threat_slots == threat == THREAT_SLOTS
    calm = ub.evaluate(sc, plan, static_world(sc, plan.n_uavs))  # calm only when asked
    assert calm.threat_slots == 0 and calm.ee != met.ee
    # the same seed draws the same world; a further reset draws a fresh one
    assert _fly(env, seed=7)[0]["uav_1"]["world_seed"] == plan.world_seed
    assert _fly(env, seed=None)[0]["uav_0"]["world_seed"] != plan.world_seed


def test_a_disturbed_scenario_without_a_world_is_refused(windy):
    sc, _ = windy
    env = ub.parallel_env(sc, seed=0)
    _fly(env, seed=1)
    plan = env.plan()
    bare = ub.Plan(plan.positions, plan.tx_power_w)  # the arrays without the world seed
    with pytest.raises(
        ub.PlanError, match=r"has disturbances \(wind, mobility\): pass world="
    ) as e:
        ub.evaluate(sc, bare)
    assert "\n" not in str(e.value)
    with pytest.raises(ub.PlanError, match="has disturbances"):
        ub.evaluate_batch(sc, plan.positions[None], plan.tx_power_w[None])
    world = make_world(sc, plan.n_uavs, plan.world_seed)  # an explicit world is used
    np.testing.assert_array_equal(
        ub.evaluate(sc, bare, world).ee_per_slot, ub.evaluate(sc, plan).ee_per_slot
    )


def test_a_part_of_an_episode_is_refused_with_its_lengths(windy):
    sc, _ = windy
    env = ub.parallel_env(sc, seed=0)
    env.reset(seed=0)
    for _ in range(3):
        env.step({a: np.full(3, 0.5, np.float32) for a in env.agents})
    with pytest.raises(ub.PlanError, match=f"the world has {T} slots, the plan 3"):
        ub.evaluate(sc, env.plan())


def test_batched_env_worlds_are_make_world_of_their_seeds(windy):
    sc, _ = windy
    env = BatchedUAVEnv(sc, n_envs=3, seed=5)
    env.reset()
    rng = np.random.default_rng(0)
    steps = [env.step(rng.uniform(size=(3, env.n_uavs, 3)))[3]["slot_metrics"] for _ in range(T)]
    positions = env.positions_history.swapaxes(0, 1)
    own = metrics_from_steps(sc, steps, positions, env.wind_history, env.world(0))
    assert len(set(env.world_seeds)) == 3
    for i, seed in enumerate(env.world_seeds):
        again, mine = make_world(sc, env.n_uavs, seed), env.world(i)
        for name in ("users_m", "wind_mps", "gps_noise_m", "threat_from_slot"):
            a, b = getattr(again, name), getattr(mine, name)
            assert (a is None and b is None) or np.array_equal(a, b), name
        assert mine.seed == seed == env.plan(i).world_seed
        assert ub.evaluate(sc, env.plan(i)).summary() == own[i].summary()


def test_cli_scores_a_saved_env_plan_in_its_world(windy, tmp_path, capsys):
    sc, scen = windy
    env = ub.parallel_env(sc, seed=3)
    _fly(env, seed=2)
    plan = env.plan()
    path = tmp_path / "episode.npz"
    plan.save(path)
    assert ub.Plan.load(path).world_seed == plan.world_seed
    want = ub.evaluate(sc, plan)
    assert main(["evaluate", str(path), "--scenario", str(scen), "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    assert got["ee"] == want.ee and got["threat_slots"] == THREAT_SLOTS
    assert got["world_seed"] == plan.world_seed
    assert main(["evaluate", str(path), "--scenario", str(scen)]) == 0
    text = capsys.readouterr().out.splitlines()
    assert text[0].startswith(f"EE {want.ee / 1e6:.4f} Mbit/J, ")
    assert f"seed {plan.world_seed} (carried by the plan)" in text[1]
    assert any(line.split()[:3] == ["ee", f"{want.ee / 1e6:.6g}", "Mbit/J"] for line in text)
    other = str(plan.world_seed + 1)
    assert main(["evaluate", str(path), "--scenario", str(scen), "--world-seed", other]) == 2
    err = capsys.readouterr().err
    assert "disagrees with the plan's world seed" in err and len(err.splitlines()) == 1


def test_popup_only_needs_no_seed_and_is_never_scored_calm(tiny):
    start = ub.deploy(tiny).start[0]
    popup = {"center": [float(v) for v in start], "radius_m": 100, "slot": POPUP_SLOT}
    sc = ub.load_scenario("tiny", overrides={"disturbances": {"popup_threat": popup}})
    t, m = sc.params.n_slots, 2
    hover = ub.Plan(np.broadcast_to(ub.deploy(tiny).start, (t + 1, m, 2)), np.full((t, m), 0.1))
    assert ub.evaluate(sc, hover).threat_slots == THREAT_SLOTS  # the same in every world
    assert ub.evaluate(tiny, hover).threat_slots == 0


def test_calm_scenario_is_unaffected(tiny, tmp_path):
    env = ub.parallel_env(tiny, seed=0, init="random")
    infos, ee, threat = _fly(env, seed=4)
    assert all(info["world_seed"] is None for info in infos.values())
    plan = env.plan()
    assert plan.world_seed is None and env.env.world_seeds is None and env.env.world() is None
    met = ub.evaluate(tiny, plan)
    assert met.ee == ee and met.threat_slots == threat
    path = tmp_path / "calm.npz"
    plan.save(path)
    with np.load(path) as data:
        assert sorted(data.files) == ["positions", "tx_power_w"]  # the file as before


def test_world_seed_is_saved_checked_and_optional(tmp_path):
    pos, pw = np.zeros((3, 1, 2)), np.ones((2, 1))
    old = tmp_path / "old.npz"
    np.savez(old, positions=pos, tx_power_w=pw)  # a plan file of an older version
    assert ub.Plan.load(old).world_seed is None
    seeded = ub.Plan(pos, pw, world_seed=np.uint32(2**32 - 1))
    assert seeded.world_seed == 2**32 - 1 and type(seeded.world_seed) is int
    seeded.save(tmp_path / "new.npz")
    assert ub.Plan.load(tmp_path / "new.npz").world_seed == 2**32 - 1
    for bad in (-1, 1.5, True, "3", 2**63):
        with pytest.raises(ub.PlanError, match="world_seed"):
            ub.Plan(pos, pw, world_seed=bad)
    np.savez(tmp_path / "bad.npz", positions=pos, tx_power_w=pw, world_seed=np.array([1, 2]))
    with pytest.raises(ub.PlanError, match="world_seed must be one integer"):
        ub.Plan.load(tmp_path / "bad.npz")
