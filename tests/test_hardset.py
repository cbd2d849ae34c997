"""The hard set (uavbench/report/hardset.py): the choice rule, and a set written from a
small pool store whose plans `evaluate` confirms and whose profile expands."""

from __future__ import annotations

from pathlib import Path

import pytest

import uavbench as ub
from uavbench import pool
from uavbench.jobs import expand_jobs, load_profile
from uavbench.plan import Plan
from uavbench.report import hardset
from uavbench.runner import run_jobs


def _row(name, family, tier, spread, feasible=True):
    return {
        "instance": name,
        "family": family,
        "tier": tier,
        "spread (%)": f"{spread:.2f}",
        "best known (Mbit/J)": "5.0" if feasible else "-",
    }


def test_the_choice_takes_hard_instances_first_in_turn_over_families():
    rows = [
        _row("s1", "static", "hard", 1.0),
        _row("s2", "static", "hard", 9.0),
        _row("s3", "static", "hard", 5.0),
        _row("p1", "popup", "hard", 0.5),
        _row("p2", "popup", "easy", 7.0),
        _row("w1", "windy", "open", 3.0),
        _row("x", "windy", "open", 99.0, feasible=False),  # nothing feasible: never chosen
    ]
    chosen = [r["instance"] for r in hardset.choose(rows, size=5, min_hard=3)]
    # max(min_hard, size // 2) = 3 hard ones: popup's, then static's largest spread first,
    # in turn over the families; then the rest in turn (popup, static, windy)
    assert chosen == ["p1", "s2", "s3", "p2", "s1"]
    assert "x" not in [r["instance"] for r in hardset.choose(rows, size=10, min_hard=0)]
    assert len(hardset.choose(rows, size=2, min_hard=1)) == 2


@pytest.fixture(scope="module")
def pool_store(tmp_path_factory):
    """A pool of a few static and pop-up instances, run without bounds."""
    root = tmp_path_factory.mktemp("pool")
    folder = root / "p"
    pool.write_pool(folder, 6, seed=5, log=lambda *_: None, families=("static", "popup"))
    profile = load_profile(folder / "profile.yaml")
    jobs, _ = expand_jobs(profile)
    store = root / "store"
    run_jobs(jobs, store, n_workers=2, progress=False, log=lambda *_: None)
    return store


def test_a_hard_set_is_written_with_cards_plans_and_a_profile(pool_store, tmp_path):
    from uavbench.cli import main

    out = tmp_path / "hard"
    assert main(["hard-set", str(pool_store), "--out", str(out), "--size", "3"]) == 0
    names = sorted(p.stem for p in out.glob("*.yaml") if p.stem != "profile")
    assert len(names) == 3 and all(n.startswith("hard-0") for n in names)
    cards = (out / "cards.md").read_text().splitlines()
    assert sum(line.startswith("| hard-0") for line in cards) == 3
    for name in names:
        sc = ub.load_scenario(out / f"{name}.yaml")
        assert sc.name == name
        metrics = ub.evaluate(sc, Plan.load(out / "plans" / f"{name}.npz"))
        assert metrics.feasible  # the best-known plan is checkable with `evaluate`
    raw = (out / "profile.yaml").read_text().replace(f"{out.name}/", f"{out}/")
    (tmp_path / "profile.yaml").write_text(raw)
    jobs, notes = expand_jobs(load_profile(tmp_path / "profile.yaml"))
    assert not notes and {j.scenario_label for j in jobs} == set(names)


def test_bad_hard_set_arguments_are_one_line_errors(tmp_path, capsys):
    from uavbench.cli import main

    assert main(["hard-set", str(tmp_path), "--out", str(tmp_path / "o")]) == 2
    assert "not a results store" in capsys.readouterr().err
    assert main(["hard-set", str(tmp_path), "--out", "o", "--size", "0"]) == 2
    assert not Path("o").exists()


def test_the_shipped_hard_profile_is_the_one_the_hard_set_wrote():
    """`uavbench/profiles/hard.yaml` is a copy of `scenarios/hard/profile.yaml` (written by
    `hard-set`), and every instance it names ships with a plan that `evaluate` confirms."""
    root = Path(__file__).resolve().parents[1]
    shipped = (root / "uavbench" / "profiles" / "hard.yaml").read_text()
    assert shipped == (root / "scenarios" / "hard" / "profile.yaml").read_text()
    jobs, notes = expand_jobs(load_profile("hard"))
    assert not notes
    names = {j.scenario_label for j in jobs}
    assert len(names) == 24
    cards = (root / "scenarios" / "hard" / "cards.md").read_text()
    assert sum(f"| {name} |" in cards for name in names) == 24
    assert sum("| hard (" in line for line in cards.splitlines()) >= 8
    for name in sorted(names):
        sc = ub.load_scenario(f"hard/{name}")
        plan = Plan.load(root / "scenarios" / "hard" / "plans" / f"{name}.npz")
        assert ub.evaluate(sc, plan).feasible, name
