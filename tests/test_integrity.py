"""The store verifies itself: a record whose plan, curves or metrics changed, or whose
files are missing or unreadable, is redone on resume and refused by the report; plans
carry their problem's identity; report files appear whole; one run-all per store."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import uavbench as ub
from uavbench import store
from uavbench.atomic import commit_texts
from uavbench.cli import main
from uavbench.plan import PlanError
from uavbench.report.build import build_report
from uavbench.runner import expand_jobs, load_profile, run_jobs

TINY_PROFILE = Path(__file__).parent / "data" / "tiny-profile.yaml"


@pytest.fixture(scope="module")
def pristine(tmp_path_factory):
    root = tmp_path_factory.mktemp("pristine")
    jobs, _ = expand_jobs(load_profile(TINY_PROFILE), experiments=["main"], seeds=[0])
    run_jobs(jobs, root, n_workers=1, progress=False, log=lambda *_: None)
    return root, jobs


@pytest.fixture
def copy(pristine, tmp_path):
    root, jobs = pristine
    dest = tmp_path / "store"
    shutil.copytree(root, dest)
    return dest, jobs


def _dirs(root):
    return sorted(p for p in (root / "runs").iterdir() if p.is_dir())


def _edit_ee(job_dir):
    data = json.loads((job_dir / store.RECORD).read_text())
    data["metrics"]["ee"] *= 1.5
    (job_dir / store.RECORD).write_text(json.dumps(data))


def _delete_plan(job_dir):
    (job_dir / store.PLAN).unlink()


def _truncate_record(job_dir):
    text = (job_dir / store.RECORD).read_text()
    (job_dir / store.RECORD).write_text(text[: len(text) // 2])


def _bare_ok_record(job_dir):
    (job_dir / store.RECORD).write_text('{"status": "ok"}')


def _fake_curves(job_dir, change):
    """Give the job curves (resealed as a run would), then change or delete them."""
    rec = store.read_record(job_dir)
    store.write_curves(job_dir / store.CURVES, {"episode": [1, 2], "ee": [1.0, 2.0]})
    store.seal(rec, job_dir, {k: rec.integrity[k] for k in _IDENTITY})
    store.write_record(job_dir, rec)
    if change:
        store.write_curves(job_dir / store.CURVES, {"episode": [1, 2], "ee": [1.0, 9.0]})
    else:
        (job_dir / store.CURVES).unlink()


def _edit_field(job_dir, path, value):
    """Hand-edit one field the integrity seal does not cover (``job.seed``, ``stats``)."""
    data = json.loads((job_dir / store.RECORD).read_text())
    *parents, last = path.split(".")
    target = data
    for key in parents:
        target = target[key]
    target[last] = value
    (job_dir / store.RECORD).write_text(json.dumps(data))


def _copy_other_job(job_dir):
    """Replace the job's files with another finished job's (a copied folder)."""
    other = next(d for d in sorted(job_dir.parent.iterdir()) if d.is_dir() and d != job_dir)
    for name in (store.RECORD, store.PLAN):
        shutil.copy(other / name, job_dir / name)


def _delete_job_field(job_dir):
    data = json.loads((job_dir / store.RECORD).read_text())
    del data["job"]["method"]
    (job_dir / store.RECORD).write_text(json.dumps(data))


_IDENTITY = ("scenario", "scenario_hash", "user_seed", "n_uavs", "n_slots")

CORRUPTIONS = {
    "edited EE": (_edit_ee, "metrics were edited"),
    "deleted plan": (_delete_plan, "plan.npz is missing"),
    "half-written record": (_truncate_record, "unreadable record"),
    "status-only record": (_bare_ok_record, "the record lacks"),
    "edited curves": (lambda d: _fake_curves(d, True), "curves.csv changed"),
    "deleted curves": (lambda d: _fake_curves(d, False), "curves.csv is missing"),
    "a seed as text": (lambda d: _edit_field(d, "job.seed", "zero"), "wrong type of job.seed"),
    "stats as text": (lambda d: _edit_field(d, "stats", "x"), "wrong type of stats"),
    "wall time as text": (lambda d: _edit_field(d, "wall_s", "slow"), "wrong type of wall_s"),
    "edited stats": (
        lambda d: _edit_field(d, "stats.online_per_slot_s", 1e-9),
        "job or stats were edited",
    ),
    "another job's files": (_copy_other_job, "another job"),
    "job field deleted": (_delete_job_field, "job or stats were edited"),
}


@pytest.mark.parametrize("case", list(CORRUPTIONS))
def test_a_corrupt_job_is_refused_by_the_report_and_redone(copy, case):
    root, jobs = copy
    corrupt, message = CORRUPTIONS[case]
    victim = _dirs(root)[0]
    corrupt(victim)
    with pytest.raises(store.StoreError, match=message) as err:
        build_report(root)
    assert victim.name in str(err.value) and "re-run the run-all" in str(err.value)
    lines = []
    counts = run_jobs(jobs, root, n_workers=1, progress=False, log=lines.append)
    assert counts["done"] == 1 and counts["skipped"] == len(jobs) - 1, counts
    assert any(line.startswith("redo ") and message in line for line in lines), lines
    assert len(store.load_records(root)) == len(jobs)  # every job verifies again


def test_swapped_plans_are_detected(copy):
    root, jobs = copy
    a, b = _dirs(root)[:2]
    pa, pb = a / store.PLAN, b / store.PLAN
    tmp = a / "swap.npz"
    os.replace(pa, tmp)
    os.replace(pb, pa)
    os.replace(tmp, pb)
    with pytest.raises(store.StoreError, match="2 job\\(s\\) cannot be verified"):
        build_report(root)
    counts = run_jobs(jobs, root, n_workers=1, progress=False, log=lambda *_: None)
    assert counts["done"] == 2


def test_records_carry_the_seal(pristine):
    root, _ = pristine
    for rec in store.load_records(root):
        seal = rec.integrity
        assert seal["plan_sha256"] == store.file_sha256(rec.path / store.PLAN)
        assert seal["results_sha256"] == store.results_sha256(rec)
        assert seal["n_uavs"] == rec.dims["n_uavs"] and seal["n_slots"] == rec.dims["n_slots"]
        assert seal["scenario_hash"] == rec.provenance["scenario_hash"]


# --------------------------------------------------------------------------- plan identity


@pytest.fixture
def saved_plan(tmp_path, tiny):
    res = ub.run_method("loiter", tiny)
    path = tmp_path / "plan.npz"
    res.plan.save(path, ub.plan_identity(tiny, res.plan))
    return path


def test_evaluate_refuses_a_plan_for_another_user_seed(saved_plan, capsys):
    code = main(["evaluate", str(saved_plan), "--scenario", "tiny", "--user-seed", "5"])
    assert code == 2
    err = capsys.readouterr().err
    assert "user seed" in err and "--force" in err and err.count("\n") == 1
    assert (
        main(
            [
                "evaluate",
                str(saved_plan),
                "--scenario",
                "tiny",
                "--user-seed",
                "5",
                "--force",
                "--json",
            ]
        )
        == 0
    )


def test_evaluate_refuses_a_plan_for_another_scenario_or_length(saved_plan, tiny, capsys):
    t = tiny.params.n_slots
    assert main(["evaluate", str(saved_plan), "--scenario", "paper"]) == 2
    assert f"the plan has T = {t} slots" in capsys.readouterr().err
    other = saved_plan.parent / "other.yaml"
    raw = dict(tiny.config, name="tiny-copy", altitude_m=250)
    other.write_text(json.dumps(raw))
    assert main(["evaluate", str(saved_plan), "--scenario", str(other)]) == 2
    assert "made for scenario 'tiny'" in capsys.readouterr().err
    assert main(["evaluate", str(saved_plan), "--scenario", "tiny"]) == 0


def test_plan_identity_round_trip(saved_plan, tiny):
    ident = ub.read_plan_identity(saved_plan)
    assert ident["scenario"] == "tiny" and ident["scenario_hash"] == tiny.hash
    assert ub.identity_mismatch(ident, tiny, ub.Plan.load(saved_plan)) is None


@pytest.mark.parametrize(
    "positions",
    [
        lambda p: p.astype(np.complex128),
        lambda p: np.array([[[2**80, 0]]] * len(p), dtype=object),
        lambda p: p.astype(str),
        lambda p: p > 0,
    ],
)
def test_non_real_plan_arrays_are_refused(tiny, positions):
    plan = ub.run_method("loiter", tiny).plan
    with pytest.raises(PlanError, match="real numbers"):
        ub.Plan(positions=positions(plan.positions), tx_power_w=plan.tx_power_w)


# --------------------------------------------------------------------------- atomic report


def test_a_failing_figure_leaves_no_partial_file(tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    from uavbench.report import figures

    def broken(self, fh, **kwargs):
        fh.write(b"\x89PNG partial")
        raise OSError("disk full")

    monkeypatch.setattr(Figure, "savefig", broken)
    with pytest.raises(OSError, match="disk full"):
        figures.ee_per_slot({"a": np.ones(3)}, tmp_path / "x.png")
    assert list(tmp_path.iterdir()) == []


def test_commit_texts_moves_nothing_on_error(tmp_path, monkeypatch):
    (tmp_path / "REPORT.md").write_text("old")
    with pytest.raises(TypeError):  # the second text is not a string: nothing moves
        commit_texts([(tmp_path / "a.tex", "new"), (tmp_path / "REPORT.md", 5)])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["REPORT.md"]
    assert (tmp_path / "REPORT.md").read_text() == "old"
    import uavbench.atomic as atomic

    moved = []
    real_replace = atomic.os.replace

    def replace(src, dst):
        moved.append(Path(dst).name)
        real_replace(src, dst)

    monkeypatch.setattr(atomic.os, "replace", replace)
    commit_texts([(tmp_path / "a.tex", "new"), (tmp_path / "REPORT.md", "new")])
    assert moved == ["a.tex", "REPORT.md"]  # renamed in the given order, REPORT.md last
    assert (tmp_path / "a.tex").read_text() == (tmp_path / "REPORT.md").read_text() == "new"


# --------------------------------------------------------------------------- one run per store


def test_a_second_run_all_on_the_same_store_refuses(tmp_path):
    with store.locked(tmp_path):
        cmd = [
            sys.executable,
            "-m",
            "uavbench",
            "run-all",
            "--profile",
            str(TINY_PROFILE),
            "--out",
            str(tmp_path),
            "--no-progress",
            "--no-report",
        ]
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert out.returncode == 2
    assert f"PID {os.getpid()}" in out.stderr and "--wait" in out.stderr
    assert out.stderr.count("\n") == 1


def test_wait_queues_behind_the_holder(tmp_path):
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time; from uavbench import store\n"
            f"with store.locked(__import__('pathlib').Path({str(tmp_path)!r})):\n"
            "    print('held', flush=True); time.sleep(2)",
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    assert holder.stdout.readline().strip() == "held"
    t0 = time.time()
    with store.locked(tmp_path, wait=True):
        waited = time.time() - t0
    holder.wait(timeout=30)
    assert waited > 0.5


def test_a_scenario_edited_after_the_run_is_redone_with_its_facts(tmp_path):
    """A record (and the stored scenario facts, hence a bound key) of a scenario YAML edited
    since used to be skipped as finished and then refused by the report, forever; run-all
    now redoes the job and rewrites the facts. A YAML path as a label stays in the store."""
    from importlib import resources

    from uavbench.runner import Job, finished_or_why

    text = resources.files("uavbench.scenarios").joinpath("tiny.yaml").read_text()
    path = tmp_path / "mine.yaml"
    path.write_text(text)
    job = Job(
        experiment="main",
        method="hover",
        label="hover",
        scenario=str(path),
        scenario_label=str(path),
    )
    root = tmp_path / "store"
    quiet = {"n_workers": 1, "progress": False, "log": lambda *_: None}
    assert run_jobs([job], root, **quiet)["done"] == 1
    (facts_file,) = (root / "scenarios").iterdir()  # inside the store, a safe name
    assert facts_file.name.startswith("_tmp_")  # '/tmp/...' made safe, not a path outside
    before = json.loads(facts_file.read_text())["scenario_hash"]
    path.write_text(text.replace("count: 18}", "count: 17}", 1))
    why = finished_or_why(root / "runs" / job.dirname, job)
    assert why.startswith("its scenario changed since it ran")
    lines = []
    assert run_jobs([job], root, n_workers=1, progress=False, log=lines.append)["done"] == 1
    assert any(line.startswith("redo ") and "scenario changed" in line for line in lines)
    (facts_file,) = (root / "scenarios").iterdir()
    assert json.loads(facts_file.read_text())["scenario_hash"] != before
    build_report(root)  # the report takes the re-run record


def test_the_lock_is_reentrant_in_its_process_and_held_across_the_block(tmp_path):
    """run-all holds one lock from its tuning through its jobs (run_jobs locks again
    inside): there used to be a gap between the two in which a --wait run took the store."""
    probe = [
        sys.executable,
        "-c",
        "import sys; from pathlib import Path; from uavbench import store\n"
        "try:\n"
        f"    with store.locked(Path({str(tmp_path)!r})): pass\n"
        "except store.StoreError: sys.exit(3)",
    ]
    with store.locked(tmp_path):
        with store.locked(tmp_path):  # the same process: no deadlock, no error
            assert subprocess.run(probe, timeout=60).returncode == 3
        assert subprocess.run(probe, timeout=60).returncode == 3  # still held
    assert subprocess.run(probe, timeout=60).returncode == 0


def _slow_profile(tmp_path, n_seeds: int) -> Path:
    path = tmp_path / "slow.yaml"
    seeds = ", ".join(str(s) for s in range(n_seeds))
    path.write_text(
        f"name: slow\nbudget: quick\nseeds: [{seeds}]\nexperiments:\n  - name: main\n"
        "    methods: [{method: gpso, config: {iterations: 40}}]\n    scenarios: [tiny]\n"
    )
    return path


def _run_all_until_first_job(tmp_path, n_seeds: int, jobs: int):
    cmd = [sys.executable, "-m", "uavbench", "run-all", "--profile"]
    cmd += [str(_slow_profile(tmp_path, n_seeds)), "--out", str(tmp_path / "store")]
    cmd += ["--jobs", str(jobs), "--no-progress", "--no-report", "--no-bounds"]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env, start_new_session=True
    )
    deadline = time.monotonic() + 240
    for line in proc.stdout:
        if line.startswith(b"done "):
            return proc
        assert time.monotonic() < deadline, "no job finished in 240 s"
    raise AssertionError("run-all ended before a job finished")


def _children(pid: int) -> list[int]:
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True)
    return [int(x) for x in out.stdout.split()]


def _workers(pid: int) -> list[int]:
    """The pool's worker processes of a run-all (not multiprocessing's resource tracker)."""
    found = []
    for child in _children(pid):
        with contextlib.suppress(OSError):
            if "spawn_main" in Path(f"/proc/{child}/cmdline").read_text():
                found.append(child)
    return found


def test_ctrl_c_stops_run_all_instead_of_running_every_queued_job(tmp_path):
    import signal

    proc = _run_all_until_first_job(tmp_path, n_seeds=12, jobs=1)
    t0 = time.monotonic()
    os.killpg(proc.pid, signal.SIGINT)  # as Ctrl+C: the whole process group
    proc.communicate(timeout=120)
    assert proc.returncode == 130
    assert time.monotonic() - t0 < 60
    runs = (tmp_path / "store" / "runs").iterdir()
    finished = [d for d in runs if (d / "record.json").exists()]
    assert len(finished) <= 3, finished  # the queued jobs did not run on after the interrupt


def test_workers_die_with_a_killed_run_all(tmp_path):
    """A SIGKILLed run-all frees its lock at once; its workers used to run on, writing
    into the store a second run-all then held."""
    import signal

    proc = _run_all_until_first_job(tmp_path, n_seeds=8, jobs=2)
    workers = _workers(proc.pid)
    assert len(workers) == 2
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    deadline = time.monotonic() + 30
    while any(Path(f"/proc/{w}").exists() for w in workers) and time.monotonic() < deadline:
        time.sleep(0.2)
    alive = [w for w in workers if Path(f"/proc/{w}").exists()]
    for w in alive:  # (reaped zombies are gone; a live orphan would fail the test)
        state = Path(f"/proc/{w}/stat").read_text().split()[2]
        assert state == "Z", f"worker {w} still running after its run-all was killed"


def test_a_finished_record_is_never_overwritten_as_crashed(pristine):
    """When a worker dies (or raises) after writing its job's ok record, the runner takes
    that record instead of writing a 'worker crashed' one over it."""
    from uavbench.runner import _finished_summary

    root, jobs = pristine
    summary = _finished_summary(jobs[0], root)
    assert summary["status"] == "ok" and summary["key"] == jobs[0].key
    missing = type(jobs[0])(**{**jobs[0].__dict__, "seed": 99})
    assert _finished_summary(missing, root) is None


def test_a_killed_worker_does_not_end_the_run(tmp_path):
    """A worker that dies (OOM, kill -9) breaks its pool: every job not yet done used to be
    recorded as crashed and run-all ended. The jobs go on in a fresh pool, the one that was
    running included (it crashed once), and every job finishes."""
    import signal

    proc = _run_all_until_first_job(tmp_path, n_seeds=8, jobs=2)
    os.kill(_workers(proc.pid)[0], signal.SIGKILL)
    out = proc.communicate(timeout=300)[0].decode()
    assert proc.returncode == 0, out
    records = [store.read_record(d) for d in (tmp_path / "store" / "runs").iterdir()]
    assert len(records) == 8 and all(r.ok for r in records), out
