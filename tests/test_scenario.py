"""Strict scenario loading: every bad input is a clear error naming the field."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

import uavbench as ub
from uavbench.scenario import SCENARIO_DIR, build_scenario

SHIPPED = [
    "paper",
    "threats-2",
    "users-200",
    "users-600",
    "users-1500",
    "altitude-100",
    "altitude-200",
    "altitude-250",
    "tiny",
    "city-20k",
    "city-100k",
]


def base() -> dict:
    return yaml.safe_load((SCENARIO_DIR / "tiny.yaml").read_text())


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_scenarios_load(name):
    sc = ub.load_scenario(name)
    assert sc.name == name
    assert sc.users.shape[1] == 2 and np.isfinite(sc.users).all()
    x0, x1, y0, y1 = sc.params.area_m
    assert (sc.users[:, 0] >= x0).all() and (sc.users[:, 0] <= x1).all()
    assert (sc.users[:, 1] >= y0).all() and (sc.users[:, 1] <= y1).all()


def test_available_scenarios_lists_shipped():
    assert set(SHIPPED) <= set(ub.available_scenarios())


def test_paper_matches_spec_defaults(paper):
    p = paper.params
    assert paper.n_users == 400 and p.altitude_m == 300 and p.n_slots == 100
    assert [(t.center, t.radius_m) for t in paper.threats] == [
        ((550.0, 1200.0), 500.0),
        ((2250.0, 2500.0), 950.0),
    ]
    assert p == ub.SystemParams()  # every other parameter as in SPEC 1


def test_sweep_scenarios_have_their_sizes():
    for k in (200, 600, 1500):
        assert ub.load_scenario(f"users-{k}").n_users == k
    for h in (100, 200, 250):
        assert ub.load_scenario(f"altitude-{h}").params.altitude_m == h


def test_threats_2_keeps_the_paper_users(paper):
    sc = ub.load_scenario("threats-2")
    np.testing.assert_array_equal(sc.users, paper.users)
    assert [t.center for t in sc.threats] == [(1000.0, 2200.0), (2800.0, 1500.0)]


def test_same_seed_same_users_other_seed_other_users(paper):
    again = ub.load_scenario("paper")
    np.testing.assert_array_equal(again.users, paper.users)
    assert again.hash == paper.hash
    other = ub.load_scenario("paper", user_seed=4)
    assert other.user_seed == 4 and other.n_users == 400
    assert not np.array_equal(other.users, paper.users) and other.hash != paper.hash


def test_arrays_are_read_only(paper):
    with pytest.raises(ValueError):
        paper.users[0, 0] = 1.0


def test_overrides_and_numeric_strings():
    sc = ub.load_scenario("tiny", overrides={"system": {"bandwidth_hz": "5e6", "zeta_e": 0}})
    assert sc.params.bandwidth_hz == 5e6 and sc.params.zeta_e == 0


def _broken(**changes):
    raw = base()
    for path, value in changes.items():
        node = raw
        keys = path.split("__")
        for k in keys[:-1]:
            node = node[int(k)] if isinstance(node, list) else node.setdefault(k, {})
        last = keys[-1]
        if isinstance(node, list):
            node[int(last)] = value
        else:
            node[last] = value
    return raw


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"colour": "red"}, r"unknown key\(s\) \['colour'\]"),
        ({"users__crowds": 3}, r"users: unknown key"),
        ({"system__bandwith_hz": 1.0}, r"system: unknown key\(s\) \['bandwith_hz'\]"),
        ({"altitude_m": "high"}, "altitude_m must be a number"),
        ({"altitude_m": -5}, "altitude_m must be > 0"),
        ({"altitude_m": float("nan")}, "altitude_m must be finite"),
        ({"system__noise_dbm": float("inf")}, "system.noise_dbm must be finite"),
        ({"threats__0__radius_m": -1}, r"threats\[0\].radius_m must be > 0"),
        ({"threats__0__center": [1, 2, 3]}, r"threats\[0\].center must be a pair"),
        ({"users__hotspots__0__count": -3}, r"hotspots\[0\].count must be >= 0"),
        ({"users__hotspots__0__count": 2.5}, r"hotspots\[0\].count must be an integer"),
        ({"users__hotspots__0__std_m": -1}, r"hotspots\[0\].std_m must be >= 0"),
        ({"users__hotspots__0__center": [5000, 10]}, r"hotspots\[0\].center .* outside the area"),
        ({"users__points": [[10, 10], [2000, 10]]}, r"users.points\[1\] .* outside the area"),
        ({"uavs__launch": [-10, 0]}, "launch point .* outside the area"),
        ({"uavs__count": 41}, "uavs.count = 41 is larger than the K = 40 users"),
        ({"uavs__count": 0}, "uavs.count .* must be >= 1"),
        ({"uavs__count": "many"}, "uavs.count"),
        ({"threats": [{"center": [500, 500], "radius_m": 5000}]}, "no safe grid point"),
        ({"area_m": {"x": [10, 0], "y": [0, 1]}}, "area_m needs min < max"),
        ({"episode__slots": 0}, "episode.slots must be >= 1"),
        ({"system__v_max_mps": 0}, "v_max_mps must be > 0"),
        (
            {"system__blade_power_w": 0, "system__induced_power_w": 0},
            r"blade_power_w \+ system.induced_power_w must be > 0",
        ),
        ({"system__loss_los_db": 30}, "loss_los_db = 30 must be <= system.loss_nlos_db = 20"),
        ({"users": {"hotspots": []}}, "no users"),
        ({"seed": -1}, "seed must be >= 0"),
        ({"deploy": {"restarts": 0}}, "deploy.restarts must be >= 1"),
        ({"deploy": {"grid_m": 0.01}}, "deploy.grid_m = 0.01 m gives .* grid points"),
    ],
)
def test_bad_scenarios_name_the_field(changes, message):
    with pytest.raises(ub.ScenarioError, match=message):
        build_scenario(_broken(**changes))


def test_bad_files(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: [unclosed\n")
    with pytest.raises(ub.ScenarioError, match="not valid YAML"):
        ub.load_scenario(bad)
    bad.write_text("- 1\n- 2\n")
    with pytest.raises(ub.ScenarioError, match="must be a mapping"):
        ub.load_scenario(bad)
    bad.write_text("name: x\narea_m: {x: [0, 1], y: [0, 1]}\nusers: !!python/object:os.system {}\n")
    with pytest.raises(ub.ScenarioError, match="not valid YAML"):
        ub.load_scenario(bad)  # safe_load refuses python tags
    tiny = (SCENARIO_DIR / "tiny.yaml").read_text()
    bad.write_text(tiny + "seed: 3\n")  # a second seed: PyYAML would keep the last one
    with pytest.raises(ub.ScenarioError, match="found key 'seed' a second time") as err:
        ub.load_scenario(bad)
    assert "\n" not in " ".join(str(err.value).split())
    with pytest.raises(ub.ScenarioError, match="unknown scenario 'nope'"):
        ub.load_scenario("nope")
    with pytest.raises(ub.ScenarioError, match="not found"):
        ub.load_scenario(tmp_path / "missing.yaml")


@settings(max_examples=40, deadline=None)
@given(
    value=st.one_of(
        st.text(max_size=5),
        st.booleans(),
        st.none(),
        st.lists(st.integers(), max_size=3),
        st.floats(allow_nan=True, allow_infinity=True),
        st.integers(-10, 10),
    ),
    field=st.sampled_from(["altitude_m", "seed", "version"]),
)
def test_fuzzed_fields_load_or_fail_cleanly(value, field):
    raw = base()
    raw[field] = value
    try:
        sc = build_scenario(raw)
    except ub.ScenarioError as exc:
        assert field in str(exc)
    else:
        assert np.isfinite(sc.users).all()
