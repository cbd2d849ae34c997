"""Input and store hardening found by an audit of the CLI and input validation: each test
is one hostile input that used to give a traceback, a silent acceptance or a store that
refused itself, and now gives one line and a non-zero exit (or the right result)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from uavbench import store
from uavbench.cli import main
from uavbench.scenario import ScenarioError, load_scenario


def _tiny_text() -> str:
    from importlib import resources

    return resources.files("uavbench.scenarios").joinpath("tiny.yaml").read_text()


def _error(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert err.startswith("uavbench: error: ") and "\n" not in err, err
    return err


@pytest.mark.parametrize(
    "value",
    [
        np.float64("inf"),
        np.float32("-inf"),
        np.float64("nan"),
        float("inf"),
        np.array([1.0, np.inf, np.nan]),
        {"a": [np.inf, {"b": np.array([[np.nan]])}]},
    ],
)
def test_to_jsonable_is_strict_json_and_the_same_after_a_round_trip(value):
    """A numpy infinity used to pass as `Infinity` and come back as the string 'inf', so a
    record with an infinite metric failed its own results seal."""
    once = store.to_jsonable(value)
    text = json.dumps(once, allow_nan=False)  # strict JSON: raises on any NaN / inf left
    assert store.to_jsonable(json.loads(text)) == once


def test_a_record_with_an_infinite_metric_verifies_after_writing(tmp_path):
    record = store.Record(
        job={"experiment": "e"},
        key="e/k",
        config_hash="h",
        status="failed",
        error="x",
        metrics={"ee": np.float64("inf"), "worst_rate_bps": np.float64("nan")},
    )
    before = store.results_sha256(record)
    (tmp_path / "record.json").write_text(json.dumps(record.to_json()))
    assert '"ee": "inf"' in (tmp_path / "record.json").read_text()  # strict JSON on disk
    back = store.Record(**json.loads((tmp_path / "record.json").read_text()))
    assert store.results_sha256(back) == before
    read = store.Record.from_json(json.loads((tmp_path / "record.json").read_text()))
    assert store.results_sha256(read) == before  # numbers again, for the report
    assert read.metrics["ee"] == float("inf") and np.isnan(read.metrics["worst_rate_bps"])


def test_an_implausible_disturbance_is_refused_unless_allowed(tmp_path, capsys):
    text = _tiny_text() + "\ndisturbances: {wind: {mean_mps: [1e300, 0]}}\n"
    path = tmp_path / "windy.yaml"
    path.write_text(text)
    with pytest.raises(ScenarioError, match="wind.mean_mps = 1e\\+300 is above its plausible"):
        load_scenario(str(path))
    assert main(["scenario", "show", str(path)]) == 2
    assert "allow_unphysical" in _error(capsys)
    path.write_text(text + "allow_unphysical: true\n")
    assert load_scenario(str(path)).disturbances.wind.mean_mps[0] == 1e300


def test_every_config_flag_counts_and_a_key_given_twice_is_an_error(tmp_path, capsys):
    args = ["run", "gpso", "--scenario", "tiny", "--json", "--out", str(tmp_path)]
    args += ["--config", "n_particles=4", "--config", "iterations=2", "w=1e-3"]
    assert main(args) == 0
    settings = json.loads(capsys.readouterr().out)["stats"]["settings"]
    assert (settings["n_particles"], settings["iterations"], settings["w"]) == (4, 2, 0.001)
    twice = ["run", "gpso", "--scenario", "tiny", "--out", str(tmp_path)]
    twice += ["--config", "w=0.5", "--config", "w=0.6"]
    assert main(twice) == 2
    assert "--config w is given twice" in _error(capsys)


@pytest.mark.parametrize("value", ["5", "true", "[1]", "''"])
def test_a_learner_path_setting_of_another_type_is_one_line(value, tmp_path, capsys):
    """`--config train_scenario=5` used to raise a TypeError traceback."""
    args = ["run", "matd3", "--scenario", "tiny", "--config", f"train_scenario={value}"]
    args += ["--out", str(tmp_path)]
    assert main(args) == 2
    assert "train_scenario must be a non-empty string" in _error(capsys)


def test_a_damaged_tuned_file_is_one_line(tmp_path, capsys):
    (tmp_path / "tuned").mkdir()
    for content in ("[1, 2]", '{"version": 1, "settings": [1]}'):
        (tmp_path / "tuned" / "gpso.json").write_text(content)
        args = ["run", "gpso", "--scenario", "tiny", "--budget", "tuned", "--out", str(tmp_path)]
        assert main(args) == 2
        assert "not a tuned budget file" in _error(capsys)


def test_a_user_count_beyond_the_cap_is_refused_before_drawing(tmp_path):
    path = tmp_path / "many.yaml"
    path.write_text(_tiny_text().replace("trapped: {count: 4}", "uniform: {count: 10000000000}"))
    with pytest.raises(ScenarioError, match="users.uniform.count must be <= 1e\\+07"):
        load_scenario(str(path))


def test_a_plan_whose_header_claims_terabytes_is_refused_before_loading(tmp_path, capsys):
    import io
    import zipfile

    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        header, {"descr": "<f8", "fortran_order": False, "shape": (10**12, 2, 2)}
    )
    path = tmp_path / "bomb.npz"
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("positions.npy", b"\x93NUMPY\x01\x00" + header.getvalue()[8:])
        zf.writestr("tx_power_w.npy", b"\x93NUMPY\x01\x00" + header.getvalue()[8:])
    assert main(["evaluate", str(path), "--scenario", "tiny"]) == 2
    assert "positions claims shape (1000000000000, 2, 2)" in _error(capsys)


def test_yaml_nested_too_deeply_is_one_line(tmp_path, capsys):
    path = tmp_path / "deep.yaml"
    path.write_text("name: " + "[" * 3000 + "]" * 3000 + "\n")
    assert main(["scenario", "show", str(path)]) == 2
    assert "nested too deeply" in _error(capsys)
    assert main(["run-all", "--profile", str(path), "--dry-run"]) == 2
    assert "nested too deeply" in _error(capsys)


def test_a_profile_seed_beyond_64_bits_is_refused_up_front(tmp_path, capsys):
    """A seed of 2**64 used to pass validation and fail inside torch at run time."""
    path = tmp_path / "p.yaml"
    path.write_text(
        f"name: p\nbudget: quick\nseeds: [{2**64}]\nexperiments:\n  - name: e\n"
        "    methods: [hover]\n    scenarios: [tiny]\n"
    )
    assert main(["run-all", "--profile", str(path), "--dry-run"]) == 2
    assert "from 0 to 2**63 - 1" in _error(capsys)


def test_evaluate_json_is_strict_json_for_a_plan_far_outside_the_area(tmp_path, capsys):
    """Finite but astronomical positions overflow the acceleration to inf; `--json` used to
    print `Infinity` (not JSON). It prints the string "inf", as records hold it."""
    from uavbench.plan import Plan

    sc = load_scenario("tiny")
    t, m = sc.params.n_slots, 2
    positions = np.broadcast_to(sc.launch_m, (t + 1, m, 2)).copy()
    positions[5, 0] = [1e300, 0.0]
    positions[6, 0] = [-1e300, 0.0]
    path = tmp_path / "far.npz"
    Plan(positions=positions, tx_power_w=np.full((t, m), 0.1)).save(path)
    with np.errstate(over="ignore", invalid="ignore"):
        assert main(["evaluate", str(path), "--scenario", "tiny", "--json"]) == 0
    out = capsys.readouterr().out
    assert "Infinity" not in out and "NaN" not in out
    assert json.loads(out)["max_accel_mps2"] == "inf"


def _profile(tmp_path, extra: str) -> str:
    path = tmp_path / "p.yaml"
    path.write_text(
        "name: p\nbudget: quick\nseeds: [0]\nexperiments:\n  - name: e\n"
        f"    methods: [hover]\n    scenarios: [tiny]\n{extra}"
    )
    return str(path)


@pytest.mark.parametrize(
    "extra, message",
    [
        ("    method_config: {nosuch: {a: 1}}\n", "unknown method 'nosuch'"),
        ("    method_config: {gpso: {w: 0.5}}\n", "'gpso' is not a method of this experiment"),
        ("    tune: 5\n", "tune"),
    ],
)
def test_profile_blocks_a_run_would_refuse_are_refused_by_the_dry_run(
    tmp_path, capsys, extra, message
):
    assert main(["run-all", "--profile", _profile(tmp_path, extra), "--dry-run"]) == 2
    assert message in _error(capsys)


@pytest.mark.parametrize(
    "args",
    [
        ["deploy", "tiny", "--seed", "-1"],
        ["run", "hover", "--scenario", "tiny", "--seed", str(2**63)],
        ["scenario", "show", "tiny", "--user-seed", "-3"],
    ],
)
def test_a_seed_flag_out_of_range_names_its_option(args, tmp_path, capsys):
    """`deploy tiny --seed -1` used to print only 'expected non-negative integer'."""
    assert main([*args, "--out", str(tmp_path)] if args[0] == "run" else args) == 2
    flag = next(a for a in args if a.endswith("seed"))
    assert f"{flag} must be an integer from 0 to 2**63 - 1" in _error(capsys)


def test_an_infinite_tuning_time_budget_is_refused():
    from uavbench.tuning import Protocol, TuneError

    with pytest.raises(TuneError, match="finite number > 0"):
        Protocol("gpso", time_budget_s=float("inf"))


def test_a_hotspot_outside_the_area_is_named_in_plain_numbers(tmp_path):
    path = tmp_path / "out.yaml"
    path.write_text(_tiny_text().replace("center: [250, 300]", "center: [2500, 300]"))
    with pytest.raises(ScenarioError, match=r"center \(2500, 300\) is outside the area"):
        load_scenario(str(path))


def test_flags_that_do_nothing_say_so(tmp_path, capsys):
    """`--fleet-search` on a fixed fleet and `--world-seed` on a static world used to be
    accepted without a word."""
    from uavbench.plan import Plan

    assert main(["deploy", "tiny", "--fleet-search", "bisect", "--json"]) == 0
    assert "note: --fleet-search has no effect here" in capsys.readouterr().err
    sc = load_scenario("tiny")
    t = sc.params.n_slots
    positions = np.broadcast_to(sc.launch_m, (t + 1, 2, 2)).copy()
    path = tmp_path / "hover.npz"
    Plan(positions=positions, tx_power_w=np.full((t, 2), 0.1)).save(path)
    assert main(["evaluate", str(path), "--scenario", "tiny", "--world-seed", "3"]) == 0
    assert "note: --world-seed has no effect" in capsys.readouterr().err
