"""The command line: outputs, JSON, plots, and one-line errors with exit status 2."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import hover

import uavbench as ub
from uavbench.cli import main


def test_list_json(capsys):
    assert main(["list", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert "paper" in info["scenarios"] and "hover" in info["methods"]


def test_scenario_show_and_csv(tmp_path, capsys):
    csv = tmp_path / "users.csv"
    assert main(["scenario", "show", "paper", "--csv", str(csv), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["users"] == 400
    users = np.loadtxt(csv, delimiter=",", skiprows=1)
    np.testing.assert_allclose(users, ub.load_scenario("paper").users, atol=1e-3)


def test_deploy_json_and_plot(tmp_path, capsys):
    png = tmp_path / "map.png"
    assert main(["deploy", "paper", "--json", "--plot", str(png)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["n_uavs"] == 4 and sum(out["takm"]["cluster_sizes"]) == 400
    assert min(min(row) for row in out["takm"]["threat_margin_m"]) >= 0
    assert min(min(row) for row in out["ckm"]["threat_margin_m"]) < 0
    assert png.stat().st_size > 10_000


def test_deploy_fleet_search_override(capsys):
    assert main(["deploy", "paper", "--fleet-search", "bisect", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert (out["n_uavs"], out["fleet_rule"], out["fleet_search"]) == (4, "algorithm2", "bisect")
    assert main(["deploy", "paper", "--n-uavs", "5", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["fleet_search"] is None


def test_evaluate_plan_file(tmp_path, capsys, tiny):
    plan = hover(tiny, ub.deploy(tiny).start)
    plan.save(tmp_path / "plan.npz")
    assert main(["evaluate", str(tmp_path / "plan.npz"), "--scenario", "tiny", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["ee"] == ub.evaluate(tiny, plan).ee


def test_bound_json_matches_the_library(capsys, tiny):
    from uavbench.bounds import ee_upper_bounds

    assert main(["bound", "tiny", "--json", "--jobs", "1"]) == 0
    out = json.loads(capsys.readouterr().out)
    lib = ee_upper_bounds(tiny, ub.deploy(tiny))
    for kind, bound in lib.items():
        assert out["bounds"][kind]["value"] == bound.value, kind
    assert out["power_sweep"]["fractions"][-1] == 1.0
    loiter = ub.run_method("loiter", tiny).metrics
    assert out["power_sweep"]["ee"][-1] == loiter.ee  # the sweep's P_max point is loiter


def test_bound_two_processes_give_the_same_numbers(capsys):
    assert main(["bound", "tiny", "--json", "--jobs", "1"]) == 0
    one = json.loads(capsys.readouterr().out)["bounds"]
    assert main(["bound", "tiny", "--json", "--jobs", "2"]) == 0
    two = json.loads(capsys.readouterr().out)["bounds"]
    assert {k: v["value"] for k, v in one.items()} == {k: v["value"] for k, v in two.items()}


def test_user_errors_are_one_line(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\narea_m: {x: [0, 10], y: [0, 10]}\nusers: {points: [[50, 5]]}\n")
    cases = [
        ["scenario", "show", "nope"],
        ["deploy", str(bad)],
        ["evaluate", str(tmp_path / "missing.npz"), "--scenario", "tiny"],
    ]
    for argv in cases:
        proc = subprocess.run(
            [sys.executable, "-m", "uavbench", *argv], capture_output=True, text=True
        )
        assert proc.returncode == 2, (argv, proc.stderr)
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("uavbench: error:"), proc.stderr
        assert "Traceback" not in proc.stderr


def test_usage_errors_are_one_line(capsys):
    """argparse's own errors: one line naming the problem and where the help is."""
    for argv in (["frob"], ["run-all", "--jobs", "x"], ["run"]):
        with pytest.raises(SystemExit) as info:
            main(argv)
        assert info.value.code == 2, argv
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1 and "error:" in lines[0] and "--help)" in lines[0], lines


def test_run_all_refuses_flags_that_do_nothing(tmp_path, capsys):
    out = ["--profile", "quick", "--out", str(tmp_path / "store")]
    assert main(["run-all", *out, "--no-report", "--pdf"]) == 2
    assert "--pdf" in capsys.readouterr().err
    assert main(["run-all", *out, "--address", "10.0.0.1:6379"]) == 2
    assert "--address" in capsys.readouterr().err
    assert not (tmp_path / "store").exists()


def test_closed_stdout_stops_quietly():
    """``python -m uavbench list | head -1``: no broken-pipe error, exit 141 like a
    shell's. The pipe's reading end is closed before the command starts, so every write
    fails."""
    read_end, write_end = os.pipe()
    os.close(read_end)
    argv = ["list"]
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "uavbench", *argv], stdout=write_end, stderr=subprocess.PIPE
        )
    finally:
        os.close(write_end)
    assert proc.returncode == 141
    err = proc.stderr.decode()
    assert "error" not in err and "Broken pipe" not in err and "Traceback" not in err, err


def test_run_one_method_writes_a_record(tmp_path, capsys):
    out = tmp_path / "store"
    argv = ["run", "loiter", "--scenario", "tiny", "--seed", "3", "--out", str(out), "--json"]
    assert main(argv) == 0
    rec = json.loads(capsys.readouterr().out)
    assert rec["status"] == "ok" and rec["key"] == "single/loiter/tiny/seed3"
    assert rec["metrics"]["ee"] == ub.run_method("loiter", ub.load_scenario("tiny")).metrics.ee
    assert len(list(out.glob("runs/*/plan.npz"))) == 1


def test_run_rejects_unknown_method_and_setting(tmp_path, capsys):
    assert main(["run", "nope", "--scenario", "tiny", "--out", str(tmp_path)]) == 2
    assert "unknown method 'nope'" in capsys.readouterr().err
    argv = ["run", "opso", "--scenario", "tiny", "--out", str(tmp_path), "--config", "speed=3"]
    assert main(argv) == 2
    assert "unknown setting(s) ['speed']" in capsys.readouterr().err
    assert not (tmp_path / "runs").exists()
