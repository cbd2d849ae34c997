"""The hard set: instances chosen from tiered pools, with cards and best-known plans
(docs/hard.md, "The hard set").

``python -m uavbench hard-set STORE [STORE ...] --out DIR`` reads the pool stores (each
written by ``run-all`` on a ``pool`` profile), tiers their instances with the report's
rule (:mod:`uavbench.report.pool`) and chooses ``size`` of them (:func:`choose`):

* only instances with a feasible run (an instance no method can serve ranks nothing);
* the hard ones first, at least ``min_hard`` of them when there are, taken in turn from
  each family, the largest spread between the methods first (an infeasible run counting
  0, as the report's IQM does), so the set separates the methods;
* the rest filled in turn over the families with the other tiers, largest spread first.

It writes ``DIR/<name>.yaml`` (the instance, byte for byte the pool's file but for its
``name:``), ``DIR/plans/<name>.npz`` (the best known feasible plan, which ``python -m
uavbench evaluate DIR/plans/<name>.npz --scenario DIR/<name>.yaml`` scores) and
``DIR/cards.md`` (one line per instance: family, knobs, tier, why, best known, and the
capability that should matter there) and ``DIR/profile.yaml``, the ``hard`` profile that
runs every method on the set (:func:`profile_text`; the instances are named
``<DIR's name>/<name>``, as the package's ``scenarios/hard/`` ships them). Nothing is
written under the checkout unless ``--out`` names it.
"""

from __future__ import annotations

import copy
import shutil
from collections import defaultdict
from pathlib import Path

import yaml

from ..atomic import atomic_write_text
from ..evaluator import evaluate
from ..generator import TRAIN_SEED_MIN
from ..plan import Plan
from ..pool import REALISED_BOUNDS, world_kind
from ..scenario import load_scenario
from ..store import load_records
from .build import problem_references
from .pool import instance_rows

CAPABILITY = {
    "static": "trajectory and power optimisation beyond the loiter circle",
    "walking": "tracking users that walk",
    "windy": "flying against the wind (feedback on the drift)",
    "popup": "replanning around a threat that appears",
    "storm": "feedback under wind, walking users, on/off users and a pop-up threat",
    "spreading": "recovering from, and staying ahead of, a growing threat zone",
    "evacuation": "following hotspots that move to shelters",
    "surge": "re-association when a share of a hotspot arrives",
    "failure": "re-associating the users of a UAV that fails",
    "myopic": "planning with a sensing radius (users and threats seen late)",
}
"""Per generator family, the capability an instance of it should reward (the cards)."""


def pool_rows(store: Path) -> list[dict]:
    """The tiered rows of one pool store (:func:`uavbench.report.pool.instance_rows`), each
    with its records and the path of its instance."""
    records = load_records(store)
    references, _ = problem_references(store)
    rows = instance_rows(records, references)
    by_name = defaultdict(list)
    for r in records:
        if r.ok:
            by_name[r.scenario_label].append(r)
    for row in rows:
        row["records"] = by_name[row["instance"]]
        row["path"] = row["records"][0].job["scenario"]
    return rows


def _spread(row: dict) -> float:
    return float(row["spread (%)"]) if row["spread (%)"] != "-" else -1.0


def _round_robin(rows: list[dict], n: int) -> list[dict]:
    """Up to ``n`` rows taken in turn from each family, the largest spread first."""
    by_family: dict[str, list[dict]] = defaultdict(list)
    for row in sorted(rows, key=lambda r: (-_spread(r), r["instance"])):
        by_family[row["family"]].append(row)
    out = []
    while len(out) < n and any(by_family.values()):
        for family in sorted(by_family):
            if by_family[family] and len(out) < n:
                out.append(by_family[family].pop(0))
    return out


def choose(rows: list[dict], size: int = 24, min_hard: int = 8) -> list[dict]:
    """The hard set's instances (module docstring), in the order chosen."""
    usable = [r for r in rows if r["best known (Mbit/J)"] != "-"]
    hard = [r for r in usable if r["tier"] == "hard"]
    picked = _round_robin(hard, max(min_hard, size // 2))
    rest = [r for r in usable if r not in picked]
    return picked + _round_robin(rest, size - len(picked))


def _best_record(row: dict):
    feasible = [r for r in row["records"] if r.feasible]
    return max(feasible, key=lambda r: r.ee_bit_per_j)


def card(name: str, row: dict, ee_bit_per_j: float) -> str:
    """The one-line card of an instance (a row of ``cards.md``)."""
    why = f" ({row['why']})" if row["why"] else ""
    knobs = f"K {row['K']}, M {row['M (fleet)']}, R_min {row['R_min tightness']}"
    return (
        f"| {name} | {row['family']} | {knobs}, threats {row['threats']} | "
        f"{row['tier']}{why} | {ee_bit_per_j / 1e6:.4f} ({row['found by']}) | "
        f"{CAPABILITY.get(row['family'], '-')} |"
    )


HARD_BUDGET = "paper"
HARD_METHOD_CONFIG = {
    "gpso": {"n_particles": 100, "iterations": 200, "threads": 1},
    "matd3-strong": {"episodes": 150, "train_generator_seed": TRAIN_SEED_MIN},
}
"""The hard set's budgets, sized so that the profile fills about 2 hours on 2 cores
(docs/hard.md): every method at the paper's budget (the SCA and the NLP and their MPCs
as the paper runs them), except GPSO at 100 particles x 200 iterations a slot (the
paper's 250 x 400 is five times the evaluations) and ``matd3-strong`` at 150 episodes,
trained on the first training instance of each test instance (the training range of
generator seeds, :func:`uavbench.generator.training_instance`): it never sees the test
map. An experiment's ``method_config``, so that the labels keep the meaning they have in
the other profiles."""
HARD_METHODS = ["loiter", "gpso", "sca", "nlp", "matd3-strong"]
"""The methods of the issue's spread test, open loop on the static instances."""
HARD_LOOP_METHODS = [
    {"method": "loiter", "label": "loiter-replay", "controller": "replay"},
    {"method": "gpso", "label": "gpso-replan", "controller": "replan"},
    {"method": "sca", "label": "sca-mpc", "controller": "replan"},
    {"method": "nlp", "label": "nlp-mpc", "controller": "replan"},
    {"method": "matd3-strong", "controller": "replan"},
    {"method": "sca", "label": "sca-clairvoyant", "controller": "clairvoyant"},
]
"""The same methods in closed loop on the dynamic instances, and the clairvoyant reference
(given the realised world: a best known, which the report keeps out of the ranking)."""
REALISED_HARD_BOUNDS = REALISED_BOUNDS
"""The hard set's realised-world bounds: the pool's settings (:data:`uavbench.pool.
REALISED_BOUNDS`: 30 slots a group, each drifting user a box of its positions over the
group, 4 power points and 100 boxes; at 8 power points and 400 boxes, before user boxes,
two drifting worlds took more than 20 minutes on 2 cores without finishing; still
certified)."""


def profile_text(chosen: list[tuple[str, str]], folder: str) -> str:
    """The ``hard`` profile of the (name, :func:`~uavbench.pool.world_kind`) instances:
    every method of the spread test on the set, 5 seeds, with full-precision bounds on
    the static instances and realised-world bounds on the dynamic ones whose world is one
    for every seed."""
    by_kind: dict[str, list] = {"static": [], "dynamic": [], "seeded": []}
    for name, kind in chosen:
        by_kind[kind].append({"scenario": f"{folder}/{name}", "label": name})
    static, dynamic, seeded = by_kind["static"], by_kind["dynamic"], by_kind["seeded"]
    experiments = []
    for exp, methods, scenarios, bounds, loop in (
        ("hard-static", HARD_METHODS, static, True, False),
        ("hard-dynamic", HARD_LOOP_METHODS, dynamic, REALISED_HARD_BOUNDS, True),
        ("hard-seeded", HARD_LOOP_METHODS, seeded, REALISED_HARD_BOUNDS, True),
    ):
        if scenarios:
            e = {"name": exp, "closed_loop": loop, "methods": copy.deepcopy(methods)}
            e["method_config"] = copy.deepcopy(HARD_METHOD_CONFIG)
            e["scenarios"] = scenarios
            if bounds:
                e["bounds"] = copy.deepcopy(bounds)
            experiments.append(e)
    profile = {
        "name": "hard",
        "description": (
            f"The hard set ({len(chosen)} instances), 5 seeds, every method at its hard budget"
        ),
        "budget": HARD_BUDGET,
        "seeds": [0, 1, 2, 3, 4],
        "experiments": experiments,
    }
    head = "# Written by `python -m uavbench hard-set` with the set (docs/hard.md).\n"
    return head + yaml.safe_dump(profile, sort_keys=False, default_flow_style=None, width=100)


def write_hard_set(stores: list[Path], out: Path, size: int = 24, min_hard: int = 8, log=print):
    """Choose and write the hard set (module docstring); returns the rows chosen. Every
    plan is scored again with ``evaluate`` before it is written: it must be feasible and
    give the stored EE."""
    rows = [row for store in stores for row in pool_rows(Path(store))]
    chosen = choose(rows, size, min_hard)
    (out / "plans").mkdir(parents=True, exist_ok=True)
    lines = [
        "# The hard set: one card per instance",
        "",
        "Written by `python -m uavbench hard-set` from the pool stores "
        f"{', '.join(f'`{s}`' for s in stores)} (docs/hard.md). Best known: the highest "
        "feasible EE in those stores, Mbit/J; its plan is `plans/<instance>.npz`.",
        "",
        "| instance | family | knobs | tier (why) | best known (by) | capability |",
        "|---|---|---|---|---|---|",
    ]
    kinds = []
    for i, row in enumerate(chosen, start=1):
        name = f"hard-{i:02d}-{row['family']}"
        text = Path(row["path"]).read_text(encoding="utf-8")
        kinds.append((name, world_kind(yaml.safe_load(text).get("disturbances"))))
        text = text.replace(f"name: {row['instance']}\n", f"name: {name}\n", 1)
        atomic_write_text(out / f"{name}.yaml", text)
        best = _best_record(row)
        plan_src = Path(best.path) / "plan.npz"
        shutil.copyfile(plan_src, out / "plans" / f"{name}.npz")
        scenario = load_scenario(out / f"{name}.yaml")
        metrics = evaluate(scenario, Plan.load(out / "plans" / f"{name}.npz"))
        if not metrics.feasible or abs(metrics.ee - best.ee_bit_per_j) > 1e-9 * best.ee_bit_per_j:
            raise RuntimeError(f"{name}: the stored best plan does not score as recorded")
        lines.append(card(name, row, float(metrics.ee)))
        log(f"{name}: {row['instance']} ({row['tier']}), best {metrics.ee / 1e6:.4f} Mbit/J")
    atomic_write_text(out / "cards.md", "\n".join(lines) + "\n")
    atomic_write_text(out / "profile.yaml", profile_text(kinds, out.name))
    return chosen
