"""A newcomer's first hour (issue 30): a console that tells the truth (feasible or not,
no share below 1 shown as 100 %), solver warnings caught per job, the profiles' labels
runnable by name, a default store outside the committed tree, a deliberate publish,
bounds beside the jobs instead of before them."""

from __future__ import annotations

import importlib
import json
import subprocess
import sys
import warnings
from pathlib import Path

import pytest
from conftest import console_metrics
from hypothesis import given
from hypothesis import strategies as st

from uavbench import store
from uavbench.console import pct_text, result_words
from uavbench.jobs import Job
from uavbench.runner import BoundTask, beside, run_job, summary_line

REPO = Path(__file__).parents[1]


# --------------------------------------------------------------------------- the console


def test_pct_text_by_hand():
    assert pct_text(1.0) == "100 %"
    assert pct_text(0.0) == "0 %"
    assert pct_text(0.9996) == "99.96 %"
    assert pct_text(0.5) == "50.0 %"
    assert pct_text(1e-5) == "0.001 %"
    assert pct_text(0.99999999999) != "100.0 %"


@given(st.floats(min_value=0.0, max_value=1.0, allow_nan=False))
def test_pct_text_never_rounds_to_the_ends(share):
    number = float(pct_text(share).split()[0])
    if share < 1.0:
        assert number < 100.0, (share, pct_text(share))
    if share > 0.0:
        assert number > 0.0, (share, pct_text(share))


def test_an_infeasible_run_says_so_with_why():
    """The issue's case: a record with feasible false, coverage 0.9996, 16 rate violations
    was printed as 'coverage 100.0 %, unsafe slots 0.0 %' with no word of it."""
    words = result_words(console_metrics(feasible=False, coverage=0.9996, rate_violations=16))
    assert words == (
        "EE 5.0094 Mbit/J, infeasible (16 rate violations), coverage 99.96 %, unsafe slots 0 %"
    )
    assert result_words(console_metrics()).startswith("EE 5.0094 Mbit/J, feasible, coverage 100 %")
    invalid = result_words(console_metrics(feasible=False, valid=False, dynamics_violations=1))
    assert "infeasible (1 dynamics violation)" in invalid and invalid.endswith(", INVALID")


def test_summary_line_of_a_job_and_of_a_bound():
    job = {"key": "k", "status": "ok", "wall_s": 1.0, "metrics": console_metrics(), "warnings": []}
    assert summary_line(job) == (
        "done   k: EE 5.0094 Mbit/J, feasible, coverage 100 %, unsafe slots 0 % (1.0 s)"
    )
    bound = {"key": "bounds/paper", "status": "ok", "wall_s": 1.0, "bound": 5.5656e6}
    assert summary_line(bound) == "done   bounds/paper: EE upper bound 5.5656 Mbit/J (1.0 s)"


# --------------------------------------------------------------------------- warnings


def _hover_job(**kw) -> Job:
    return Job(
        experiment="main",
        method="hover",
        label="hover",
        scenario="tiny",
        scenario_label="tiny",
        **kw,
    )


def test_a_jobs_warnings_are_caught_kept_and_printed_once(tmp_path, monkeypatch):
    methods = importlib.import_module("uavbench.methods")  # (ub.methods is a function)
    real = methods.run_method

    def warns(*args, **kwargs):
        for _ in range(3):
            warnings.warn("Solution may be inaccurate", UserWarning, stacklevel=1)
        warnings.warn("old API", DeprecationWarning, stacklevel=1)  # hidden, as by Python
        return real(*args, **kwargs)

    monkeypatch.setattr(methods, "run_method", warns)
    job = _hover_job()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # none may escape the job
        summary = run_job(job, tmp_path)
    record = store.read_record(tmp_path / "runs" / job.dirname)
    assert record.ok and store.verify_record(record) is None
    (entry,) = record.warnings
    assert entry["category"] == "UserWarning" and entry["count"] == 3
    assert entry["message"] == "Solution may be inaccurate"
    assert entry["where"].startswith("test_first_hour.py:")
    (line,) = summary["warnings"]
    assert line.startswith(f"warning {job.key}: test_first_hour.py:")
    assert line.endswith("UserWarning: Solution may be inaccurate (x3)")
    assert "1 kind(s) of warning" in summary_line(summary)


def test_a_record_without_warnings_still_loads(tmp_path):
    """Records written before the field existed have none: they load as []."""
    job = _hover_job()
    run_job(job, tmp_path)
    path = tmp_path / "runs" / job.dirname / store.RECORD
    data = json.loads(path.read_text())
    assert data.pop("warnings") == []
    path.write_text(json.dumps(data))
    assert store.read_record(path.parent).warnings == []
    data["warnings"] = "not a list"
    path.write_text(json.dumps(data))
    with pytest.raises(store.StoreError, match="wrong type of warnings"):
        store.read_record(path.parent)


# --------------------------------------------------------------------------- bounds beside


def _bound(i: int) -> BoundTask:
    return BoundTask(spec={}, label=f"b{i}", key=f"k{i}")


def test_bounds_go_beside_the_jobs_not_before():
    jobs = [_hover_job(seed=s) for s in range(5)]
    order = beside([_bound(0), _bound(1)], jobs, n_workers=2)
    names = [getattr(t, "name", None) if isinstance(t, BoundTask) else t.seed for t in order]
    assert names == [0, 1, "bounds/b0", 2, 3, "bounds/b1", 4]
    assert beside([_bound(0)], [], 2) == [_bound(0)]
    assert beside([], jobs, 2) == jobs
    one = beside([_bound(0)], jobs[:2], 1)
    assert isinstance(one[1], BoundTask) and len(one) == 3


# --------------------------------------------------------------------------- labels


def test_list_shows_the_labels_the_reports_use():
    out = subprocess.run(
        [sys.executable, "-m", "uavbench", "list"], capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    lines = {line.split()[0]: line for line in out.stdout.splitlines() if line.startswith("  ")}
    assert "sca, closed loop with controller replan" in lines["sca-mpc"]
    assert "matd3, init=takm" in lines["matd3-takm"]
    assert "loiter, closed loop with controller track" in lines["loiter-track"]


def test_run_takes_a_label(tmp_path):
    from uavbench.cli import _resolve_label, build_parser

    parser = build_parser()
    args = parser.parse_args(["run", "sca-mpc", "--out", str(tmp_path)])
    assert _resolve_label(args) == ("sca", {}, "quick", "replan")
    args = parser.parse_args(["run", "matd3-takm", "--config", "episodes=3"])
    assert _resolve_label(args) == ("matd3", {"init": "takm", "episodes": 3}, "quick", None)
    args = parser.parse_args(["run", "sca-mpc", "--controller", "track"])
    with pytest.raises(ValueError, match="contradicts"):
        _resolve_label(args)
    args = parser.parse_args(["run", "hover", "--budget", "paper"])
    assert _resolve_label(args) == ("hover", {}, "paper", None)


def test_run_of_a_label_end_to_end(tmp_path):
    cmd = [sys.executable, "-m", "uavbench", "run", "loiter-track", "--scenario", "tiny"]
    out = subprocess.run(
        cmd + ["--out", str(tmp_path)], capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("done   single/loiter-track/tiny/seed0: EE "), out.stdout
    (job_dir,) = (tmp_path / "runs").iterdir()
    record = store.read_record(job_dir)
    assert record.job["method"] == "loiter" and record.job["controller"] == "track"


def test_the_unknown_name_is_still_one_line(tmp_path):
    cmd = [sys.executable, "-m", "uavbench", "run", "no-such-method", "--out", str(tmp_path)]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and out.stderr.count("\n") == 1, out.stderr


# --------------------------------------------------------------------------- stores


def test_default_stores_are_outside_the_committed_tree():
    from uavbench.cli import build_parser

    parser = build_parser()
    assert parser.parse_args(["run", "hover"]).out == "runs/single"
    assert parser.parse_args(["tune", "gpso"]).out == "runs/tune"
    ignored = subprocess.run(
        ["git", "check-ignore", "-q", "runs/quick/runs/x/record.json"], cwd=REPO
    )
    if (REPO / ".git").exists():
        assert ignored.returncode == 0, "runs/ must be ignored by git"


def test_publish_copies_exactly_the_report(tmp_path):
    from uavbench.report.publish import publish

    root, dest = tmp_path / "store", tmp_path / "pub"
    (root / "figures").mkdir(parents=True)
    for name in ("REPORT.md", "tables.tex", "index.html"):
        (root / name).write_text(name)
    (root / "figures" / "a.png").write_bytes(b"png")
    (root / "runs").mkdir()  # the store: not published
    (dest / "figures").mkdir(parents=True)
    (dest / "figures" / "old.png").write_bytes(b"stale")
    written = publish(root, dest)
    assert sorted(p.relative_to(dest).as_posix() for p in written) == [
        "REPORT.md",
        "figures/a.png",
        "index.html",
        "tables.tex",
    ]
    assert not (dest / "figures" / "old.png").exists() and not (dest / "runs").exists()
    (root / "figures" / "drawn-earlier.png").write_bytes(b"an older report's figure")
    again = publish(root, dest, figures=[root / "figures" / "a.png"])  # what the build drew
    assert "figures/drawn-earlier.png" not in {p.relative_to(dest).as_posix() for p in again}
    assert sorted(p.name for p in (dest / "figures").iterdir()) == ["a.png"]
    (root / "REPORT.md").unlink()
    with pytest.raises(ValueError, match="no built report"):
        publish(root, dest)
    assert (dest / "REPORT.md").read_text() == "REPORT.md"  # left as it was
