"""The results store: one directory per job, written atomically.

Layout under the store root (``--out``, default ``runs/<profile>/``)::

    runs/<job-dir>/plan.npz      the plan (positions, tx_power_w), re-scorable
    runs/<job-dir>/curves.csv    per-episode training curves (learners only)
    runs/<job-dir>/record.json   job, status, metrics, stats, provenance
    scenarios/<label>-<id>.json  per scenario of the jobs: its TAKM and CKM deployments
                                 (and the key of its bound file; of a world that depends
                                 on the seed, ``bound_keys``: world seed -> key)
    bounds/<key>.json            certified EE bounds and the power sweep of a problem, or
                                 of one world seed's world (experiments with ``bounds:``;
                                 uavbench.references)

``record.json`` is written last, through a temporary file and ``os.replace``,
so its presence means the job is complete: a run killed at any moment leaves
either a whole record or none (stray ``*.tmp`` files are removed on the next
run). A job whose record says ``"status": "ok"`` and verifies
(:func:`verify_record`: the sha256 of its plan, curves and results, and the plan's
identity) is skipped when the same command runs again; any other job is redone.
``ROOT/.lock`` keeps a second run-all out (:func:`locked`).
"""

from __future__ import annotations

import contextlib
import csv
import fcntl
import functools
import hashlib
import json
import os
import platform
import subprocess
import sys
from dataclasses import dataclass, field, fields
from importlib import metadata
from pathlib import Path
from typing import Any, ClassVar

from .atomic import TMP_SUFFIX, atomic_open, atomic_write_text
from .jsonable import file_sha256, from_jsonable, to_jsonable
from .plan import PlanError, read_plan_identity
from .version import __version__

SCENARIOS = "scenarios"
BOUNDS = "bounds"
RECORD = "record.json"
PLAN = "plan.npz"
CURVES = "curves.csv"
TRACKED_LIBRARIES = (
    "numpy",
    "scipy",
    "torch",
    "casadi",
    "cvxpy",
    "clarabel",
    "pyswarms",
    "pettingzoo",
    "gymnasium",
    "ray",
    "pandas",
)


class StoreError(ValueError):
    """A results directory that is missing or holds an unreadable record."""


@dataclass
class Record:
    """One job's result, as ``record.json`` holds it.

    Every field is JSON-ready. A record with ``status == "ok"`` has every field
    of :data:`OK_FIELDS`; a failed one has ``error`` (and usually ``traceback``).
    """

    job: dict
    """The :class:`~uavbench.jobs.Job` as a dict (method, label, config, budget, scenario,
    scenario_label, user_seed, overrides, n_uavs, seed, experiment)."""
    key: str
    """experiment/label/scenario_label/seed."""
    config_hash: str
    status: str
    """"ok" or "failed"."""
    wall_s: float | None = None
    """Wall time of the whole job, s (None: the worker crashed)."""
    provenance: dict = field(default_factory=dict)
    """Package version, git commit, library versions, platform, scenario hash."""
    metrics: dict = field(default_factory=dict)
    """The evaluator's scalar metrics (:meth:`~uavbench.evaluator.Metrics.summary`)."""
    per_slot: dict = field(default_factory=dict)
    """(T,) lists from the evaluator: ee, coverage, total_power_w, reward."""
    final_rates_bps: list = field(default_factory=list)
    """(K,) user rates of the last slot, bit/s."""
    users_per_uav_final: list = field(default_factory=list)
    """(M,) users served by each UAV in the last slot."""
    deployment: dict = field(default_factory=dict)
    """The problem's deployment (:meth:`~uavbench.deploy.Deployment.to_dict`)."""
    dims: dict = field(default_factory=dict)
    """M, K, T, N and the k-means iterations (:class:`~uavbench.methods.Dims`)."""
    r_min_bps: float | None = None
    plan_facts: dict = field(default_factory=dict)
    """What a bound's :func:`~uavbench.bounds.covers` reads of the plan: ``start_m`` (M, 2)
    and ``min_tx_power_w`` (empty in records written before it existed: not covered)."""
    stats: dict = field(default_factory=dict)
    """The method's stats plus run_method's common fields (timing, op counts, settings)."""
    integrity: dict = field(default_factory=dict)
    """What :func:`verify_record` checks: sha256 of ``plan.npz``, of ``curves.csv`` (None
    without one) and of the published results (:func:`results_sha256`), and the plan's
    identity (scenario, scenario hash, user seed, M, T)."""
    error: str | None = None
    traceback: str | None = None
    warnings: list = field(default_factory=list)
    """The warnings the job raised while it ran (a solver's "Solution may be inaccurate",
    say), once each: {category, message, where (file:line), count}; caught per job by the
    runner (:func:`uavbench.runner.run_job`), printed once with the job's key and counted
    in the report. Not part of the seal: they describe the run, not its results."""
    path: Path | None = field(default=None, compare=False)
    """The job directory the record was read from (not stored)."""

    OK_FIELDS: ClassVar[tuple[str, ...]] = (
        "provenance",
        "metrics",
        "per_slot",
        "final_rates_bps",
        "users_per_uav_final",
        "deployment",
        "dims",
        "r_min_bps",
        "stats",
    )

    @property
    def ok(self) -> bool:
        """True for a finished, successful job."""
        return self.status == "ok"

    # typed views of what the report reads; the fields stay the JSON that was written

    @property
    def ee_bit_per_j(self) -> float:
        """The plan's energy efficiency, bit/J (SPEC 7)."""
        return float(self.metrics["ee"])

    @property
    def feasible(self) -> bool:
        """Whether the plan met every constraint (False for a failed job)."""
        return bool(self.metrics.get("feasible", False))

    @property
    def safety_violation_pct(self) -> float:
        """Share of (slot, UAV) pairs inside a keep-out zone, %."""
        return float(self.metrics["safety_violation_pct"])

    @property
    def method(self) -> str:
        """The registered method."""
        return self.job["method"]

    @property
    def label(self) -> str:
        """The method's label in its profile (the method's name unless it set one)."""
        return self.job["label"]

    @property
    def experiment(self) -> str:
        return self.job["experiment"]

    @property
    def scenario_label(self) -> str:
        return self.job["scenario_label"]

    @property
    def seed(self) -> int:
        return self.job["seed"]

    @property
    def controller(self) -> str | None:
        """The closed-loop controller (None: an open-loop job)."""
        return self.job.get("controller")

    def to_json(self) -> dict:
        """The record as written to ``record.json``."""
        out = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "path"}
        return to_jsonable(out)

    @classmethod
    def from_json(cls, data: Any, where: str = "record") -> Record:
        """A record from parsed JSON; :class:`StoreError` naming what is missing or wrong."""
        if not isinstance(data, dict):
            raise StoreError(f"{where}: a record must be a JSON object")
        names = {f.name for f in fields(cls)} - {"path"}
        unknown = set(data) - names
        if unknown:
            raise StoreError(f"{where}: unknown field(s) {sorted(unknown)}")
        missing = [k for k in ("job", "key", "config_hash", "status") if k not in data]
        if data.get("status") == "ok":
            missing += [k for k in cls.OK_FIELDS if data.get(k) in (None, {}, [])]
        elif data.get("status") == "failed":
            missing += [] if data.get("error") else ["error"]
        elif "status" in data:
            raise StoreError(f"{where}: status must be 'ok' or 'failed', got {data['status']!r}")
        if missing:
            raise StoreError(f"{where}: the record lacks {', '.join(missing)}")
        if not isinstance(data["job"], dict) or not isinstance(data.get("metrics", {}), dict):
            raise StoreError(f"{where}: job and metrics must be JSON objects")
        wrong = _wrong_types(data)
        if wrong:
            raise StoreError(f"{where}: wrong type of {', '.join(wrong)}")
        for name in ("metrics", "per_slot", "final_rates_bps"):
            if name in data:
                data[name] = from_jsonable(data[name])
        return cls(**data)


_OBJECT_FIELDS = (
    "provenance",
    "per_slot",
    "deployment",
    "dims",
    "plan_facts",
    "stats",
    "integrity",
)
_JOB_TEXT = ("experiment", "method", "label", "scenario", "scenario_label")


def _wrong_types(data: dict) -> list[str]:
    """The fields of a parsed record whose JSON type is not what the suite writes (a hand
    edit the integrity seal does not cover): named, so the record is refused, not read."""
    job = data["job"]
    wrong = [f"job.{k}" for k in _JOB_TEXT if k in job and not isinstance(job[k], str)]
    seed = job.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        wrong.append("job.seed")
    wrong += [k for k in ("key", "config_hash") if not isinstance(data[k], str)]
    wrong += [
        k for k in _OBJECT_FIELDS if data.get(k) is not None and not isinstance(data[k], dict)
    ]
    found = data.get("warnings", [])
    if not isinstance(found, list) or not all(isinstance(w, dict) for w in found):
        wrong.append("warnings")
    for k in ("wall_s", "r_min_bps"):
        value = data.get(k)
        if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float))):
            wrong.append(k)
    return wrong


def write_curves(path: Path, curves: dict[str, list]) -> None:
    """Per-episode curves (equal-length columns) as CSV, atomically."""
    names = list(curves)
    rows = zip(*(curves[n] for n in names), strict=True)
    with atomic_open(path, "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(names)
        writer.writerows(rows)


def read_curves(path: Path) -> dict[str, list[float]]:
    """Curves written by :func:`write_curves` (numeric columns as floats); a
    :class:`StoreError` naming the file and the row for anything else."""
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except UnicodeDecodeError:
        raise StoreError(f"{path}: not a text CSV file") from None
    except csv.Error as exc:
        raise StoreError(f"{path}: not a CSV file ({exc})") from None
    if not rows:
        raise StoreError(f"{path}: empty curves file (no header)")
    names = rows[0]
    cols: dict[str, list] = {n: [] for n in names}
    for i, row in enumerate(rows[1:], start=2):
        if len(row) != len(names):
            raise StoreError(f"{path}: row {i} has {len(row)} field(s), the header {len(names)}")
        for n, v in zip(names, row, strict=True):
            try:
                cols[n].append(float(v))
            except ValueError:
                cols[n].append(v)
    return cols


def save_plan(path: Path, plan, identity: dict | None = None) -> None:
    """The plan as ``.npz`` with its identity, atomically (Plan.save writes through a temp
    file)."""
    plan.save(path, identity)


RESULT_FIELDS = ("metrics", "per_slot", "final_rates_bps", "users_per_uav_final", "plan_facts")
"""The record fields the report publishes, covered by :func:`results_sha256`."""


def results_sha256(record: Record) -> str:
    """sha256 of the record's published results (canonical JSON of RESULT_FIELDS)."""
    blob = {name: to_jsonable(getattr(record, name)) for name in RESULT_FIELDS}
    return hashlib.sha256(json.dumps(blob, sort_keys=True).encode()).hexdigest()


JOB_FIELDS = ("job", "key", "config_hash", "stats", "deployment", "dims", "r_min_bps")
"""The record fields that say which job ran and how (the report publishes ``stats``: times,
operation counts, settings), covered by :func:`job_sha256`."""


def job_sha256(record: Record) -> str:
    """sha256 of the record's job and run facts (canonical JSON of JOB_FIELDS)."""
    blob = {name: to_jsonable(getattr(record, name)) for name in JOB_FIELDS}
    return hashlib.sha256(json.dumps(blob, sort_keys=True, default=str).encode()).hexdigest()


def seal(record: Record, job_dir: Path, identity: dict) -> None:
    """Fill ``record.integrity`` from the files in ``job_dir`` and the results."""
    curves = job_dir / CURVES
    record.integrity = {
        "plan_sha256": file_sha256(job_dir / PLAN),
        "curves_sha256": file_sha256(curves) if curves.is_file() else None,
        "results_sha256": results_sha256(record),
        "job_sha256": job_sha256(record),
        **identity,
    }


def job_dirname(key: str, config_hash: str) -> str:
    """A job's folder name in the store, from its key and config hash (``Job.dirname``)."""
    return f"{str(key).replace('/', '__')}__{config_hash}"


def verify_record(record: Record) -> str | None:
    """Why a finished record cannot be trusted, or None: its plan or curves are missing,
    unreadable or changed since the run, its results were edited, or its plan was made
    for another problem. Failed records have nothing to verify."""
    if not record.ok:
        return None
    seal_ = record.integrity
    if not seal_:
        return "the record has no integrity seal (written by an older uavbench)"
    job_dir = Path(record.path)
    plan = job_dir / PLAN
    if not plan.is_file():
        return f"{PLAN} is missing"
    if file_sha256(plan) != seal_.get("plan_sha256"):
        return f"{PLAN} changed since the run (sha256 mismatch)"
    curves = job_dir / CURVES
    want_curves = seal_.get("curves_sha256")
    if want_curves is not None and not curves.is_file():
        return f"{CURVES} is missing"
    if want_curves is not None and file_sha256(curves) != want_curves:
        return f"{CURVES} changed since the run (sha256 mismatch)"
    if results_sha256(record) != seal_.get("results_sha256"):
        return "the record's metrics were edited since the run (sha256 mismatch)"
    if "job_sha256" in seal_ and job_sha256(record) != seal_["job_sha256"]:  # newer seals
        return "the record's job or stats were edited since the run (sha256 mismatch)"
    if record.path is not None and Path(record.path).name != job_dirname(
        record.key, record.config_hash
    ):
        return f"the record is that of another job ({record.key}) than its folder's"
    try:
        identity = read_plan_identity(plan)
    except PlanError as exc:
        return str(exc)
    keys = ("scenario_hash", "user_seed", "n_uavs", "n_slots")
    if identity is None or any(identity.get(k) != seal_.get(k) for k in keys):
        return f"{PLAN} was made for another problem than the record's"
    return None


def write_record(job_dir: Path, record: Record) -> None:
    """The job's record, written last and atomically."""
    job_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_text(job_dir / RECORD, json.dumps(record.to_json(), indent=1))


def read_record(job_dir: Path) -> Record | None:
    """The record of a job directory, or None when the job never finished."""
    path = job_dir / RECORD
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise StoreError(f"{path}: unreadable record ({exc})") from exc
    record = Record.from_json(data, where=str(path))
    record.path = Path(job_dir)
    return record


PROBLEM_FIELDS = ("scenario", "user_seed", "overrides", "n_uavs")
"""The job fields that define its problem: scenario, user seed, overrides, fleet size."""


def problem_spec(job: dict) -> dict:
    """A job's (or a spec's) problem fields."""
    return {k: job.get(k) for k in PROBLEM_FIELDS}


def problem_key(job: dict) -> str:
    """The problem of a job (or of a spec) as the key that the scenario facts, the bound
    files' owners and the report's per-problem tables share."""
    return json.dumps(problem_spec(job), sort_keys=True)


def world_key(job: dict, world_seed: int) -> str:
    """The problem of a job (or of a spec) in the world of ``world_seed`` (SPEC 10-11): the
    key the report files a realised-world bound of a world that depends on the seed under
    (:func:`reference_key`); never equal to a :func:`problem_key`."""
    return json.dumps({**problem_spec(job), "world_seed": int(world_seed)}, sort_keys=True)


def world_seed_of(job: dict) -> int | None:
    """The seed of the world a job's run flies (SPEC 10): a closed-loop job (a
    ``controller``) flies ``make_world(scenario, M, seed)`` of its own ``seed``
    (:func:`uavbench.closedloop.run_closed_loop`, whose realised plan carries it as
    ``Plan.world_seed``); an open-loop job flies no world (None)."""
    return None if job.get("controller") is None else int(job["seed"])


def reference_key(references: dict, job: dict) -> str:
    """The key of ``references`` (the report's :func:`problem_key` or
    :func:`world_key` -> stored references) that a job's run is compared
    with: its own world's (:func:`world_seed_of`) where that world has references of its
    own (a world that depends on the seed), else its problem's."""
    seed = world_seed_of(job)
    if seed is not None:
        own = world_key(job, seed)
        if own in references:
            return own
    return problem_key(job)


def references_of(references: dict, job: dict) -> dict | None:
    """The stored references a job's run is compared with (:func:`reference_key`), or
    None: a world that depends on the seed has none of its problem, only per world seed."""
    return references.get(reference_key(references, job))


def facts_bound_keys(facts: dict) -> dict[str, tuple[str, str | None]]:
    """(label, bound key or None) of a problem's facts under its :func:`problem_key` and,
    for a world that depends on the seed, of each world seed's world (``bound_keys``, in
    seed order) under its :func:`world_key`."""
    out = {problem_key(facts["spec"]): (facts["label"], facts.get("bound_key"))}
    for seed, key in facts.get("bound_keys", {}).items():
        out[world_key(facts["spec"], int(seed))] = (f"{facts['label']} (world seed {seed})", key)
    return out


def write_scenario_facts(root: Path, name: str, facts: dict) -> None:
    """A scenario's facts (its spec, hash and deployments) under ``scenarios/``, atomically."""
    folder = Path(root) / SCENARIOS
    folder.mkdir(parents=True, exist_ok=True)
    atomic_write_text(folder / f"{name}.json", json.dumps(to_jsonable(facts), indent=1))


def read_scenario_facts(root: Path) -> list[dict]:
    """Every scenario's facts written by :func:`write_scenario_facts`."""
    return [read_scenario_facts_file(p) for p in sorted((Path(root) / SCENARIOS).glob("*.json"))]


def read_scenario_facts_file(path: Path) -> dict:
    """One facts file of :func:`write_scenario_facts`; :class:`StoreError` if unreadable."""
    try:
        facts = json.loads(Path(path).read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise StoreError(
            f"{path}: unreadable scenario facts ({exc}); delete the file and "
            "run the same run-all again to rewrite it"
        ) from exc
    if not isinstance(facts, dict) or not isinstance(facts.get("spec"), dict):
        raise StoreError(
            f"{path}: scenario facts without a 'spec'; delete the file and "
            "run the same run-all again to rewrite it"
        )
    return facts


def write_references(root: Path, refs: dict) -> None:
    """A problem's bounds and power sweep (:mod:`uavbench.references`) under ``bounds/``,
    named by their key, atomically."""
    folder = Path(root) / BOUNDS
    folder.mkdir(parents=True, exist_ok=True)
    atomic_write_text(folder / f"{refs['key']}.json", json.dumps(to_jsonable(refs), indent=1))


def read_references(root: Path) -> dict[str, dict]:
    """Every stored problem's references, by key; a bound's value is a float (-inf: no
    plan of its class is feasible, SPEC 10)."""
    out = {}
    for path in sorted((Path(root) / BOUNDS).glob("*.json")):
        try:
            refs = json.loads(path.read_text())
            for bound in refs.get("bounds", {}).values():  # "-inf": certified infeasible
                bound["value"] = from_jsonable(bound["value"])
            out[refs["key"]] = refs
        except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError) as exc:
            raise StoreError(
                f"{path}: unreadable bound file ({exc}); delete it and run the same "
                "run-all again to recompute it"
            ) from exc
    return out


LOCK = ".lock"


@contextlib.contextmanager
def locked(root: Path, wait: bool = False):
    """Hold the store's lock (``ROOT/.lock``, an exclusive ``flock`` released when the
    process ends, however it ends) for the block. Another holder is a :class:`StoreError`
    naming its PID, or, with ``wait``, a wait until it lets go. Re-entrant: a block inside
    one of this process on the same store holds the same lock (run-all holds it from its
    tuning through its jobs, with no gap for another run to take it)."""
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    held = root.resolve()
    if held in _HELD:
        yield
        return
    fd = os.open(root / LOCK, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
        except BlockingIOError:
            holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "?"
            raise StoreError(
                f"{root} is in use by another run-all (PID {holder}); wait for it, or pass "
                "--wait to queue behind it"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        _HELD.add(held)
        try:
            yield
        finally:
            _HELD.discard(held)
    finally:
        os.close(fd)  # releases the lock


_HELD: set[Path] = set()
"""The stores this process holds the lock of (:func:`locked`)."""


def clean_partial(root: Path) -> int:
    """Remove temporary files a killed run left behind; returns how many."""
    removed = 0
    patterns = (f"runs/*/.*{TMP_SUFFIX}", f"{SCENARIOS}/.*{TMP_SUFFIX}", f"{BOUNDS}/.*{TMP_SUFFIX}")
    for tmp in [path for pattern in patterns for path in root.glob(pattern)]:
        tmp.unlink(missing_ok=True)
        removed += 1
    return removed


REDO_HINT = (
    "re-run the run-all that wrote this store with the same --out (finished jobs are "
    "skipped, this one is redone), or delete the job's directory"
)


def load_records(root: str | Path, verify: bool = True) -> list[Record]:
    """Every finished record under ``root`` (ok and failed), sorted by experiment, method,
    scenario and seed. With ``verify`` (the report), a record that cannot be read or does
    not verify (:func:`verify_record`) is a :class:`StoreError` naming the job and the fix:
    the report never publishes a number it cannot check."""
    root = Path(root)
    if not (root / "runs").is_dir():
        raise StoreError(f"{root}: no results store here (expected {root / 'runs'})")
    records, bad = [], []
    for job_dir in sorted((root / "runs").iterdir()):
        if not job_dir.is_dir():
            continue
        try:
            rec = read_record(job_dir)
        except StoreError as exc:
            bad.append(str(exc))
            continue
        why = verify_record(rec) if (rec is not None and verify) else None
        if why is not None:
            bad.append(f"{rec.key} ({job_dir.name}): {why}")
        elif rec is not None:
            records.append(rec)
    if bad:
        more = f" (and {len(bad) - 3} more)" if len(bad) > 3 else ""
        raise StoreError(
            f"{root}: {len(bad)} job(s) cannot be verified: {'; '.join(bad[:3])}{more}; {REDO_HINT}"
        )
    job_order = ("experiment", "label", "scenario_label", "seed")
    return sorted(records, key=lambda r: tuple(str(r.job.get(k)) for k in job_order))


def _git_commit() -> str:
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=5
        )
        if out.returncode != 0:
            return "unknown"
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=here,
            capture_output=True,
            text=True,
            timeout=5,
        )
        return out.stdout.strip() + ("-dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


@functools.cache
def code_commit() -> str:
    """The git commit (``-dirty`` with uncommitted changes) of the checkout when this
    process first asked: the code it imported. The runner asks when a worker starts, so a
    record names the code it ran with even when the checkout moves on under a long run."""
    return _git_commit()


def provenance(scenario) -> dict:
    """Package version, git commit, library versions, platform, scenario hash.

    ``git_commit`` is :func:`code_commit`, the code the process started with. When the
    checkout has changed since (a commit, or an edit, under a running run-all), the
    record also carries ``git_commit_at_record`` (:func:`note_moved_checkout`, checked
    when the job starts and again when it ends): modules imported late may then come
    from the newer code, and the report counts such records. Restart a long run after
    changing its code, or run it from a clone of its own (README)."""
    libs = {}
    for name in TRACKED_LIBRARIES:
        try:
            libs[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    prov = {
        "uavbench": __version__,
        "git_commit": code_commit(),
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "libraries": libs,
        "scenario_hash": scenario.hash,
    }
    note_moved_checkout(prov)
    return prov


def note_moved_checkout(prov: dict) -> None:
    """Add ``git_commit_at_record`` to a record's provenance when the checkout is no longer
    at the commit the process started with (see :func:`provenance`)."""
    now = _git_commit()
    if now != prov.get("git_commit") and "git_commit_at_record" not in prov:
        prov["git_commit_at_record"] = now
