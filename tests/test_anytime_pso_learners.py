"""Anytime curves of GPSO / OPSO (baselines/pso.py: the iteration ladder) and of the
learners (learners/train.py: greedy evaluations during training), on ``tiny``."""

from __future__ import annotations

import dataclasses
import importlib

import numpy as np
import pytest

import uavbench as ub
from uavbench.anytime import check_curve
from uavbench.baselines import pso
from uavbench.baselines.pso import pyswarms_logging_off
from uavbench.methods import make_problem
from uavbench.settings import SettingsError

with pyswarms_logging_off():  # pyswarms' import would open report.log in the cwd
    pytest.importorskip("pyswarms")
torch = pytest.importorskip("torch")

from uavbench.learners import train  # noqa: E402
from uavbench.learners.matd3 import MATD3Config  # noqa: E402

PSO_BUDGET = {"n_particles": 10, "iterations": 6}
SMALL = dict(
    episodes=6,
    actor_hidden=(32, 32),
    critic_hidden=(32, 32),
    batch_size=32,
    learning_starts=32,
    progress=False,
)
"""test_learners' tiny training: 6 episodes of 20 slots, 2 x 32 networks."""


def check_record_curve(res) -> list:
    """The record's curve: checked, several points, before the run's end, ending at the
    best of its earlier points and the returned plan's EE (the last point is that plan)."""
    curve = res.stats["anytime"]
    check_curve(curve)
    points = curve["points"]
    assert len(points) > 1
    assert points[-1][0] <= res.stats["wall_total_s"]
    assert res.metrics.feasible
    earlier = [p[3] for p in points[:-1] if p[3] is not None]
    assert points[-1][3] == max([*earlier, res.metrics.ee])
    return points


def reference_pso_plan(problem, settings, seed: int, optimise_power: bool) -> ub.Plan:
    """solve_pso's slot loop without the ladder probe (pyswarms gets the objective itself)."""
    m, t_slots = problem.n_uavs, problem.scenario.params.n_slots
    positions = np.empty((t_slots + 1, m, 2))
    positions[0] = problem.start
    power = np.empty((t_slots, m))
    init_seq, swarm_seq = np.random.SeedSequence(seed).spawn(2)
    rng = np.random.default_rng(init_seq)
    previous = None
    objective = pso.SlotObjective(problem.scenario, m, optimise_power, settings.threads)
    with objective, pso.seeded_global_numpy(swarm_seq):
        for t in range(t_slots):
            init = pso.initial_swarm(rng, settings.n_particles, m, optimise_power, previous)
            last_move = positions[t] - positions[t - 1] if t > 0 else None
            previous = pso.optimise_slot(
                objective, positions[t], init, settings, last_move
            ).decision
            pos, pw = objective.decode(previous[None], positions[t], last_move)
            positions[t + 1], power[t] = pos[0], pw[0]
    return ub.Plan(positions=positions, tx_power_w=power)


@pytest.mark.parametrize("name", ["gpso", "opso"])
def test_pso_ladder_curve_and_unchanged_plan(tiny, monkeypatch, name):
    built, ladder_plans = [], pso.ladder_plans

    def capture(*args):
        built.extend(ladder_plans(*args))
        return built

    monkeypatch.setattr(pso, "ladder_plans", capture)
    res = ub.run_method(name, tiny, seed=2, budget=PSO_BUDGET)
    points = check_record_curve(res)
    assert res.stats["anytime_iterations"] == [1, 2, 4, 6]
    assert res.stats["anytime_scoring_s"] > 0  # the ladder's plans, scored after the run
    assert [p[2] for p in points] == [10 * i * tiny.params.n_slots for i in (1, 2, 4, 6)]
    assert len(built) == len(points)
    np.testing.assert_array_equal(built[-1].positions, res.plan.positions)  # i = I
    np.testing.assert_array_equal(built[-1].tx_power_w, res.plan.tx_power_w)
    for plan in built:  # each rung a valid plan from the deployment
        assert ub.evaluate(tiny, plan).valid
        np.testing.assert_array_equal(plan.positions[0], res.plan.positions[0])
    settings = pso.GPSO.resolve_budget(PSO_BUDGET)
    problem = make_problem(tiny, clustering=settings.clustering)
    ref = reference_pso_plan(problem, settings, 2, optimise_power=name == "opso")
    np.testing.assert_array_equal(ref.positions, res.plan.positions)
    np.testing.assert_array_equal(ref.tx_power_w, res.plan.tx_power_w)


def test_the_curves_scoring_is_taken_off_the_wall_time(tiny, monkeypatch):
    """``stats["anytime_scoring_s"]`` (a curve scored after the run) is no part of the
    method's time: the record's wall times leave it out."""
    methods = importlib.import_module("uavbench.methods")  # the package's `methods` is a function
    real = methods.solve_once

    def timed(spec, problem, settings, seed):
        solution, _ = real(spec, problem, settings, seed)
        solution.stats["anytime_scoring_s"] = 3.0
        return solution, 10.0

    monkeypatch.setattr(methods, "solve_once", timed)
    res = ub.run_method("loiter", tiny, seed=0)
    assert res.stats["wall_total_s"] == res.stats["wall_online_s"] == 7.0
    closedloop = importlib.import_module("uavbench.closedloop")
    monkeypatch.setattr(closedloop, "solve_once", timed)
    loop = closedloop.run_closed_loop("loiter", tiny, 0, "replay")
    assert 7.0 <= loop.stats["wall_offline_s"] < 10.0  # the offline solve less its scoring


def test_iteration_ladder():
    assert pso.iteration_ladder(1) == (1,)
    assert pso.iteration_ladder(8) == (1, 2, 4, 8)
    assert pso.iteration_ladder(400) == (1, 2, 4, 8, 16, 32, 64, 128, 256, 400)


def _weights(agent) -> list:
    state = agent.state_dict()
    return [t for name in ("actor", "critic", "actor_target", "critic_target")
            for t in state[name].values()]  # fmt: skip


def test_learner_curve_weights_and_cache(tiny, tmp_path):
    cfg = {**SMALL, "anytime_every": 2, "checkpoint_dir": str(tmp_path)}
    res = ub.run_method("matd3", tiny, seed=1, budget="quick", config=cfg)
    points = check_record_curve(res)
    assert [p[2] for p in points] == [40, 80, 120]  # env steps after episodes 2, 4, 6
    assert points[-1][0] == res.stats["train_wall_s"]
    off = ub.run_method("matd3", tiny, seed=1, budget="quick", config={**SMALL, "anytime_every": 0})
    np.testing.assert_array_equal(off.plan.positions, res.plan.positions)
    assert off.curves == {**res.curves, "sps": off.curves["sps"]}
    assert len(off.stats["anytime"]["points"]) == 1  # no curve: the record's end point
    again = ub.run_method("matd3", tiny, seed=1, budget="quick", config=cfg)
    assert again.stats["policy_source"] == "cache"
    assert res.stats["anytime_scoring_s"] > 0 and again.stats["anytime_scoring_s"] == 0
    assert again.stats["anytime"] == res.stats["anytime"]  # the training's own curve
    base = MATD3Config(**SMALL)
    keys = {
        train.cache_key("matd3", tiny, 2, dataclasses.replace(base, anytime_every=k), 0)
        for k in (None, 0, 3)
    }
    assert keys == {train.cache_key("matd3", tiny, 2, base, 0)}
    with pytest.raises(SettingsError):
        MATD3Config(**SMALL, anytime_every=-1)


def test_learner_weights_do_not_depend_on_the_evaluations(tiny):
    problem = make_problem(tiny)
    cfg = MATD3Config(**{**SMALL, "init": "random"})
    probe = train.AnytimeProbe(tiny, problem.deployment, 4, every=1)
    plain = train.train(tiny, cfg, seed=4, deployment=problem.deployment)
    probed = train.train(tiny, cfg, seed=4, deployment=problem.deployment, anytime=probe)
    for a, b in zip(_weights(plain.agent), _weights(probed.agent), strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    assert plain.agent.generator.get_state().equal(probed.agent.generator.get_state())
    assert len(probed.stats["anytime"]["points"]) == cfg.episodes
    assert "anytime" not in plain.stats


def test_resumed_training_ends_with_the_same_curve(tiny, tmp_path):
    problem = make_problem(tiny)
    cfg = MATD3Config(**{**SMALL, "checkpoint_every": 2})
    probe = train.AnytimeProbe(tiny, problem.deployment, 5, every=1)
    kw = {"seed": 5, "deployment": problem.deployment, "anytime": probe}
    straight = train.train(tiny, cfg, **kw)

    class Interrupt(Exception):
        pass

    def stop_at(episode, row):
        if episode == 2:  # the last checkpoint holds 2 episodes: the third is redone
            raise Interrupt

    ckpt = tmp_path / "run.pt"
    with pytest.raises(Interrupt):
        train.train(tiny, cfg, checkpoint=ckpt, callback=stop_at, **kw)
    assert len(train.load_checkpoint(ckpt)["anytime"]["points"]) == 2
    resumed = train.train(tiny, cfg, checkpoint=ckpt, **kw)
    assert resumed.stats["policy_source"] == "resumed"
    a, b = (r.stats["anytime"] for r in (straight, resumed))
    check_curve(b)
    assert [p[2:] for p in a["points"]] == [p[2:] for p in b["points"]]
    assert b["points"][-1][0] == resumed.stats["train_wall_s"]


def test_policy_controller_exposes_the_training_points(tiny):
    from uavbench.closedloop import run_closed_loop

    loop = run_closed_loop("matd3", tiny, seed=0, budget="quick", config=SMALL)
    curve = loop.stats["anytime"]
    check_curve(curve)
    train_curve = loop.stats["train_anytime"]
    assert len(curve["points"]) == len(train_curve["points"]) + 1
    assert [p[:3] for p in curve["points"][:-1]] == [p[:3] for p in train_curve["points"]]
