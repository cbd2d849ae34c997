"""Size, progress, the PettingZoo env as an outside library sees it, and figures that do
not mislead (integrity issue, parts 3 to 5)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from conftest import console_metrics

import uavbench as ub
from uavbench import store
from uavbench.channel import channel_gain, rate_bps
from uavbench.deploy import DeploymentError, max_users_per_uav, min_fleet
from uavbench.methods import check_memory
from uavbench.progress import LINE_EVERY_S, _Lines, _Silent, progress_bar
from uavbench.registry import get_method
from uavbench.settings import SettingsError

# --------------------------------------------------------------------------- size


@pytest.mark.parametrize("name", ["paper", "users-1500", "tiny"])
def test_max_users_per_uav_is_the_largest_servable_count(name):
    sc = ub.load_scenario(name)
    p = sc.params
    n = max_users_per_uav(sc)
    g0 = float(channel_gain(np.zeros(1), p)[0])

    def rate(k):
        return rate_bps(g0, p.p_max_w / k, p.bandwidth_hz / k, p)

    assert rate(n) >= p.r_min_bps
    assert n == sc.n_users or rate(n + 1) < p.r_min_bps


def test_an_impossible_fleet_fails_at_once_with_the_reason():
    """10^5 users at the paper's R_min need >= 122 UAVs: Algorithm 2 refuses before any
    k-means (it used to run TAKM for M = 1..20 first, for minutes)."""
    sc = ub.load_scenario(
        "paper",
        overrides={
            "users": {"hotspots": [], "trapped": {"count": 0}, "uniform": {"count": 100_000}}
        },
    )
    with pytest.raises(DeploymentError, match="need at least 122"):
        min_fleet(sc)


def test_min_fleet_skips_only_infeasible_sizes():
    """Starting the search at ceil(K / N_max) gives the plain search's answer."""
    sc = ub.load_scenario("users-1500")
    m, _ = min_fleet(sc)
    assert m == 11 and m >= -(-sc.n_users // max_users_per_uav(sc))


def test_memory_estimate_refuses_what_would_not_fit(paper):
    dims = ub.make_problem(paper).dims
    with pytest.raises(SettingsError, match="100 x 4 x 400 links need about"):
        check_memory(get_method("sca"), dims, available=2**28)
    check_memory(get_method("loiter"), dims, available=2**28)  # chunked: fits


# --------------------------------------------------------------------------- progress


def test_progress_prints_lines_off_a_terminal(capsys, monkeypatch):
    monkeypatch.setenv("UAVBENCH_PROGRESS", "1")
    bar = progress_bar(3, "sca", "iterations")
    assert isinstance(bar, _Lines)  # pytest's stderr is not a terminal
    for _ in range(3):
        bar.update()
    assert capsys.readouterr().err.strip().endswith("sca: 3/3 iterations (0 s)")
    assert LINE_EVERY_S <= 10


def test_progress_is_silent_in_workers(monkeypatch):
    monkeypatch.setenv("UAVBENCH_PROGRESS", "0")
    assert isinstance(progress_bar(3, "x"), _Silent)


def test_run_shows_progress_of_a_long_method(tmp_path):
    cmd = [
        sys.executable,
        "-m",
        "uavbench",
        "run",
        "sca",
        "--scenario",
        "tiny",
        "--out",
        str(tmp_path),
    ]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "sca: " in out.stderr and "iterations" in out.stderr


# --------------------------------------------------------------------------- PettingZoo


def test_reset_info_state_and_render():
    env = ub.parallel_env("tiny", seed=0, render_mode="rgb_array")
    obs, infos = env.reset(seed=3)
    start = ub.deploy(ub.load_scenario("tiny")).start
    for i, agent in enumerate(env.agents):
        np.testing.assert_allclose(infos[agent]["position"], start[i])
        np.testing.assert_allclose(infos[agent]["start"], start[i])
    state = env.state()
    assert env.state_space.contains(state)
    np.testing.assert_array_equal(state, np.concatenate([obs[a] for a in env.agents]))
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 5  # not a blank canvas
    env.step({a: np.full(3, 0.5, dtype=np.float32) for a in env.agents})
    assert not np.array_equal(env.state(), state)


def test_render_mode_and_agent_names_are_checked():
    with pytest.raises(ValueError, match="render_mode"):
        ub.parallel_env("tiny", render_mode="human")
    env = ub.parallel_env("tiny", agent_names="uav{i}")
    assert env.possible_agents == ["uav0", "uav1"]
    assert ub.parallel_env("tiny").render() is None


def test_seeded_reset_changes_only_random_starts():
    fixed = ub.parallel_env("tiny", seed=0)
    a = fixed.reset(seed=1)[1]["uav_0"]["start"]
    b = fixed.reset(seed=2)[1]["uav_0"]["start"]
    np.testing.assert_array_equal(a, b)  # TAKM: deterministic, whatever the seed
    rand = ub.parallel_env("tiny", seed=0, init="random")
    c = rand.reset(seed=1)[1]["uav_0"]["start"]
    d = rand.reset(seed=2)[1]["uav_0"]["start"]
    e = rand.reset(seed=1)[1]["uav_0"]["start"]
    assert not np.array_equal(c, d)
    np.testing.assert_array_equal(c, e)


# --------------------------------------------------------------------------- figures


def test_each_training_is_drawn_once(tmp_path):
    from uavbench.report.build import curve_sets

    def record(label, scen, train, content):
        d = tmp_path / f"{label}-{scen}"
        d.mkdir()
        store.write_curves(d / store.CURVES, {"episode": [1, 2], "return": content})
        return store.Record(
            job={"label": label, "scenario_label": scen, "seed": 0},
            key="k",
            config_hash="h",
            status="ok",
            path=d,
            stats={"settings": {"train_scenario": train}},
            integrity={"curves_sha256": store.file_sha256(d / store.CURVES)},
        )

    recs = [record("matd3", "paper", None, [1, 2]), record("matd3", "paper-u4", "paper", [1, 2])]
    learning, _ = curve_sets(recs)
    assert list(learning) == ["matd3/paper/s0"]


def _captured(monkeypatch):
    from uavbench.report import figures

    figs = []
    monkeypatch.setattr(figures, "save", lambda fig, path, pdf=False: figs.append(fig) or [])
    return figures, figs


def _overlap(a, b) -> bool:
    return not (a.x1 <= b.x0 or b.x1 <= a.x0 or a.y1 <= b.y0 or b.y1 <= a.y0)


def test_trajectory_titles_clear_the_axis_labels_above(monkeypatch, tiny):
    figures, figs = _captured(monkeypatch)
    plan = ub.run_method("loiter", tiny).plan
    figures.trajectories(tiny, {f"method {i}": plan for i in range(6)}, "x.png")
    fig = figs[0]
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    axes = fig.axes
    for upper, lower in zip(axes[:3], axes[3:], strict=True):
        xlabel = upper.xaxis.label.get_window_extent(r)
        ticks = [t.get_window_extent(r) for t in upper.get_xticklabels() if t.get_text()]
        title = lower.title.get_window_extent(r)
        assert not _overlap(xlabel, title)
        assert not any(_overlap(t, title) for t in ticks)


def test_rate_axis_tick_labels_do_not_overlap(monkeypatch):
    figures, figs = _captured(monkeypatch)
    rng = np.random.default_rng(0)
    rates = {"a": 10 ** rng.uniform(4, 8, 400), "b": 10 ** rng.uniform(5, 7, 400)}
    figures.rate_distribution(rates, 128e3, "x.png")
    fig = figs[0]
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    labels = [t.get_window_extent(r) for t in fig.axes[0].get_xticklabels() if t.get_text()]
    labels += [
        t.get_window_extent(r) for t in fig.axes[0].xaxis.get_minorticklabels() if t.get_text()
    ]
    assert len(labels) >= 2
    for i, a in enumerate(labels):
        for b in labels[i + 1 :]:
            assert not _overlap(a, b)


def test_one_unit_for_ee_on_the_console():
    from uavbench.runner import summary_line

    metrics = console_metrics(ee=5.4916e6)
    job = {"key": "k", "status": "ok", "wall_s": 1.0, "metrics": metrics}
    assert "EE 5.4916 Mbit/J" in summary_line(job)
    bound = {"key": "bounds/paper", "status": "ok", "wall_s": 1.0, "bound": 5.5656e6}
    assert "5.5656 Mbit/J" in summary_line(bound)


def test_progress_of_short_work_within_the_delay_stays_silent(capsys, monkeypatch):
    """Progress with a delay shows nothing of work that ends within it: Algorithm 2's
    search (2 s delay) on paper prints nothing."""
    monkeypatch.setenv("UAVBENCH_PROGRESS", "1")
    bar = progress_bar(5, "x", delay_s=60.0)
    bar.update()
    bar.close()
    assert capsys.readouterr().err == ""
    min_fleet(ub.load_scenario("paper"))
    assert capsys.readouterr().err == ""
