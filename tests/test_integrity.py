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
from jobgate import Gate, gate_path, launch, running, workers

import uavbench as ub
from uavbench import store
from uavbench.atomic import commit_texts
from uavbench.cli import main
from uavbench.jobs import expand_jobs, load_profile, seed_rounds
from uavbench.plan import PlanError
from uavbench.report.build import build_report
from uavbench.runner import run_job, run_jobs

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


def _blocked_flock_pids(lock: Path) -> set[int]:
    """PIDs with a request for the flock of ``lock`` blocked in the kernel (the '->' lines
    of /proc/locks: a process queued behind the holder)."""
    ino = os.stat(lock).st_ino
    pids = set()
    for line in Path("/proc/locks").read_text().splitlines():
        fields = line.split()
        if len(fields) >= 7 and fields[1] == "->" and fields[2] == "FLOCK":
            if int(fields[6].split(":")[-1]) == ino:
                pids.add(int(fields[5]))
    return pids


def test_wait_queues_behind_the_holder(tmp_path):
    """`--wait` queues behind the holder: the waiter is seen blocked on the lock while the
    holder holds it, and takes it (its PID in the lock file) once the holder lets go.
    Synchronised on states (the holder's 'held', the kernel's queue), never on a time."""
    if not Path("/proc/locks").exists():
        pytest.skip("needs /proc/locks (Linux) to see the waiter queued")
    take = "import sys; from pathlib import Path; from uavbench import store\n"
    take += f"root = Path({str(tmp_path)!r})\n"
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            take + "with store.locked(root):\n    print('held', flush=True); sys.stdin.readline()",
        ],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    waiter = None
    try:
        assert holder.stdout.readline().strip() == "held", "the holder never took the lock"
        waiter = subprocess.Popen(
            [
                sys.executable,
                "-c",
                take + "with store.locked(root, wait=True):\n"
                "    print('got', (root / store.LOCK).read_text().strip(), flush=True)",
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        deadline = time.monotonic() + 240
        while waiter.pid not in _blocked_flock_pids(tmp_path / store.LOCK):
            assert waiter.poll() is None, (
                f"the waiter ended (exit {waiter.returncode}) instead of queueing behind "
                f"the holder: {waiter.communicate()}"
            )
            assert time.monotonic() < deadline, "the waiter never queued on the lock in 240 s"
            time.sleep(0.05)
        assert waiter.poll() is None, "the waiter ended while the holder held the lock"
        holder.stdin.write("release\n")
        holder.stdin.flush()
        assert holder.wait(timeout=60) == 0, "the holder failed to let go"
        out, err = waiter.communicate(timeout=60)
        assert waiter.returncode == 0, f"the waiter failed after the holder let go: {err}"
        assert out.split() == ["got", str(waiter.pid)], (
            f"the waiter should hold the lock, its PID {waiter.pid} in the lock file: {out!r}"
        )
    finally:
        for proc in (holder, waiter):
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait(timeout=30)


def test_a_scenario_edited_after_the_run_is_redone_with_its_facts(tmp_path):
    """A record (and the stored scenario facts, hence a bound key) of a scenario YAML edited
    since used to be skipped as finished and then refused by the report, forever; run-all
    now redoes the job and rewrites the facts. A YAML path as a label stays in the store."""
    from importlib import resources

    from uavbench.freshness import finished_or_why
    from uavbench.jobs import Job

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


def _hover_jobs(tmp_path, n_seeds: int) -> tuple[Path, list]:
    """A profile of hover on tiny, seeds 0..n-1 (a fraction of a second each), and its
    jobs in the order run-all runs them with one worker (seed 0 first)."""
    path = tmp_path / "hover.yaml"
    seeds = ", ".join(str(s) for s in range(n_seeds))
    path.write_text(
        f"name: hover\nbudget: quick\nseeds: [{seeds}]\nexperiments:\n"
        "  - {name: main, methods: [hover], scenarios: [tiny]}\n"
    )
    jobs, _ = expand_jobs(load_profile(path))
    return path, seed_rounds(jobs)


def _run_all_args(profile: Path, root: Path, jobs: int) -> list[str]:
    return [
        "--profile",
        str(profile),
        "--out",
        str(root),
        "--jobs",
        str(jobs),
        "--no-progress",
        "--no-report",
        "--no-bounds",
    ]


def _ok(root: Path, job) -> bool:
    """Whether ``job`` has an ok record in the store (False while it has none, or one
    being written)."""
    with contextlib.suppress(OSError, ValueError, store.StoreError):
        record = store.read_record(root / "runs" / job.dirname)
        return record is not None and record.ok
    return False


@pytest.fixture
def gates():
    """Make :class:`jobgate.Gate` s; all closed when the test ends."""
    made = []

    def make(job, root):
        made.append(Gate(job, root))
        return made[-1]

    yield make
    for gate in made:
        gate.close()


def test_a_gate_sits_where_the_job_reads_its_cached_solve(tmp_path):
    """The gates the run-all tests park jobs at are the plan-cache entries the jobs read:
    run one job in this process; its cache entry is the gate's path."""
    _, jobs = _hover_jobs(tmp_path, 1)
    root = tmp_path / "store"
    assert run_job(jobs[0], root)["status"] == "ok"
    entries = sorted((root / "policies" / "plans").glob("*.json"))
    assert entries == [gate_path(jobs[0], root)], (
        f"the job wrote {entries}, the gate would be {gate_path(jobs[0], root)}"
    )


def test_ctrl_c_stops_run_all_instead_of_running_every_queued_job(tmp_path, gates):
    """Ctrl+C used to let the pool run every queued job to the end. One worker: seed 0
    finishes; seed 1 is parked at its gate, mid-job; seeds 2-4 queue behind it, gated
    too, so none of them can finish unless run-all lets its queue run on. SIGINT to the
    whole group (as Ctrl+C): run-all exits 130 at once and no gated job finished."""
    import signal

    profile, jobs = _hover_jobs(tmp_path, 5)
    root = tmp_path / "store"
    held = [gates(job, root) for job in jobs[1:]]
    with launch(_run_all_args(profile, root, jobs=1), tmp_path) as run:
        run.until(f"{jobs[0].key} finished", lambda: _ok(root, jobs[0]))
        run.parked(held[0])
        os.killpg(run.pid, signal.SIGINT)
        took = run.wait(timeout=60)
        assert run.proc.returncode == 130, (
            f"run-all exited {run.proc.returncode} after Ctrl+C, not 130:\n{run.output()}"
        )
    finished = [job.key for job in jobs[1:] if _ok(root, job)]
    assert finished == [], f"gated jobs finished after Ctrl+C: {finished}"
    assert took < 60, f"run-all took {took:.1f} s to stop after Ctrl+C"


def test_workers_die_with_a_killed_run_all(tmp_path, gates):
    """A SIGKILLed run-all frees its lock at once; its workers used to run on, writing
    into the store a second run-all then held. Both workers are parked mid-job at gates
    (they cannot finish) when run-all is killed; both die."""
    import signal

    profile, jobs = _hover_jobs(tmp_path, 3)
    root = tmp_path / "store"
    held = [gates(job, root) for job in jobs[1:]]
    with launch(_run_all_args(profile, root, jobs=2), tmp_path) as run:
        parked = {run.parked(gate) for gate in held}
        pool = set(workers(run.pid))
        assert len(parked) == 2 and parked == pool, (
            f"expected both of the 2 workers {sorted(pool)} parked, got {sorted(parked)}"
        )
        os.kill(run.pid, signal.SIGKILL)
        run.wait(timeout=60)
        deadline = time.monotonic() + 60  # (the kernel's SIGTERM; this bounds a hang)
        while any(running(w) for w in parked) and time.monotonic() < deadline:
            time.sleep(0.05)
        alive = [w for w in parked if running(w)]
        assert alive == [], f"workers {alive} still running 60 s after their run-all died"


def test_a_finished_record_is_never_overwritten_as_crashed(pristine):
    """When a worker dies (or raises) after writing its job's ok record, the runner takes
    that record instead of writing a 'worker crashed' one over it."""
    from uavbench.runner import _finished_summary

    root, jobs = pristine
    summary = _finished_summary(jobs[0], root)
    assert summary["status"] == "ok" and summary["key"] == jobs[0].key
    missing = type(jobs[0])(**{**jobs[0].__dict__, "seed": 99})
    assert _finished_summary(missing, root) is None


def test_a_killed_worker_does_not_end_the_run(tmp_path, gates):
    """A worker that dies (OOM, kill -9) breaks its pool: every job not yet done used to be
    recorded as crashed and run-all ended. The jobs go on in a fresh pool, the one that was
    running included (it crashed once), and every job finishes. The killed worker is the
    one parked at seed 1's gate, so it dies mid-job; the re-run is seen parked at the
    gate again (by a live worker of the new pool) before the gate opens."""
    import signal

    profile, jobs = _hover_jobs(tmp_path, 6)
    root = tmp_path / "store"
    gate = gates(jobs[1], root)
    with launch(_run_all_args(profile, root, jobs=2), tmp_path) as run:
        victim = run.parked(gate)
        os.kill(victim, signal.SIGKILL)
        run.until(f"killed worker {victim} gone", lambda: not running(victim))
        run.parked(gate)  # the job again, in the fresh pool (the victim closed its files)
        gate.release()
        run.wait(timeout=300)
        out = run.output()
        assert run.proc.returncode == 0, f"exit {run.proc.returncode}:\n{out}"
    records = {d.name: store.read_record(d) for d in (root / "runs").iterdir()}
    bad = sorted(name for name, rec in records.items() if not (rec and rec.ok))
    assert len(records) == 6 and not bad, f"{len(records)} records of 6, not ok: {bad}\n{out}"
