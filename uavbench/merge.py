"""Merge results stores filled apart: on other machines, in other sessions, under other
``--out`` folders (for example one ``run-all --seeds`` slice of a long profile each).

:func:`merge_stores` copies into the destination store

* every finished job of a source that verifies (:func:`uavbench.store.verify_record`)
  and that the destination lacks: a job is its directory name (key and config hash),
  so a job already finished and verified in the destination is kept as it is, and a
  failed or unverifiable one there is replaced;
* the bound files (``bounds/``) it lacks, and the scenario facts (``scenarios/``) of
  the problems it has none for (under any label); of a world that depends on the seed,
  the bound keys of the world seeds it lacks (facts' ``bound_keys``, where both stores'
  facts are of the same scenario, bound code and settings), so each seed's bound is found;
  facts that key no bound (a ``--no-bounds`` run's) take the source's that do;
* the caches it lacks: trained policies (``policies/*.pt``) and solved plans
  (``policies/plans/``), so later jobs in the destination load them;
* the tuned budget files (``tuned/``) it lacks, so its ``budget: tuned`` jobs resolve as
  in the source; two stores with different tuned settings for one method are refused
  (their tuned jobs would be two algorithms under one name).

A source job that does not verify is refused, named with the reason, and not copied;
failed source jobs are not copied (``run-all`` on the destination runs them). The
destination is locked like a run-all (:func:`uavbench.store.locked`), and every copy
lands whole or not at all: a job directory is assembled under ``.merge-tmp/`` and
renamed into ``runs/``; a file is copied through :func:`uavbench.atomic.atomic_open`. A merged
store is what one run-all of all the jobs would have written: ``report`` reads it and
``run-all`` skips its jobs (it still redoes a job whose settings went stale).
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path

from . import store
from .atomic import TMP_SUFFIX, atomic_open
from .freshness import finished_or_why
from .tuned import read_all_tuned

TUNED = "tuned"
"""The tuned budget files' folder (:data:`uavbench.tuned.TUNED_DIR`)."""
STAGING = ".merge-tmp"
"""Folder of the destination where a job directory is assembled before its rename."""
CACHE = "policies"
"""The runner's cache folder (trained policies; solved plans in ``plans/``)."""


@dataclass
class MergeCounts:
    """What one :func:`merge_stores` did."""

    jobs: int = 0
    kept: int = 0
    """Source jobs the destination already had, finished and verified."""
    failed_skipped: int = 0
    """Failed source jobs (not copied)."""
    bounds: int = 0
    scenarios: int = 0
    cached: int = 0
    tuned: int = 0
    """Tuned budget files copied."""
    refused: list[str] = field(default_factory=list)
    """``key (dir): reason`` of each source job that did not verify."""


def merge_stores(dest: str | Path, sources: list[str | Path], wait: bool = False) -> MergeCounts:
    """Copy what ``dest`` lacks from each store in ``sources`` (see the module doc)."""
    dest = Path(dest)
    for src in map(Path, sources):
        if not (src / "runs").is_dir():
            raise store.StoreError(f"{src}: no results store here (expected {src / 'runs'})")
        if src.resolve() == dest.resolve():
            raise store.StoreError(f"{src}: a store cannot be merged into itself")
    _check_tuned_agree(dest, sources)
    counts = MergeCounts()
    with store.locked(dest, wait=wait):
        (dest / "runs").mkdir(parents=True, exist_ok=True)
        shutil.rmtree(dest / STAGING, ignore_errors=True)  # a killed merge's leftovers
        for src in map(Path, sources):
            _merge_jobs(src, dest, counts)
            counts.bounds += _copy_missing(src / store.BOUNDS, dest / store.BOUNDS, "*.json")
            counts.scenarios += _copy_missing_facts(src, dest)
            counts.cached += _copy_missing(src / CACHE, dest / CACHE, "*.pt")
            plans_src, plans_dest = src / CACHE / "plans", dest / CACHE / "plans"
            counts.cached += _copy_missing(plans_src, plans_dest, "*.npz")  # plans first:
            counts.cached += _copy_missing(plans_src, plans_dest, "*.json")  # json commits
            counts.tuned += _copy_missing(src / TUNED, dest / TUNED, "*.json")
        shutil.rmtree(dest / STAGING, ignore_errors=True)
    return counts


def _check_tuned_agree(dest: Path, sources) -> None:
    """Refuse a merge where two of the stores hold other tuned settings for one method."""
    seen: dict[str, tuple[Path, dict]] = {}
    for root in [dest, *map(Path, sources)]:
        for content in read_all_tuned(root):
            method = content.get("method")
            first = seen.setdefault(method, (root, content["settings"]))
            if first[1] != content["settings"]:
                raise store.StoreError(
                    f"{root} and {first[0]} hold other tuned settings for {method}; merge "
                    "stores tuned alike (or delete one tuned/ file and re-run its jobs)"
                )


def _merge_jobs(src: Path, dest: Path, counts: MergeCounts) -> None:
    for job_dir in sorted((src / "runs").iterdir()):
        if not job_dir.is_dir():
            continue
        try:
            rec = store.read_record(job_dir)
        except store.StoreError as exc:
            counts.refused.append(f"{job_dir.name}: {exc}")
            continue
        if rec is None:
            continue  # never finished there
        if not rec.ok:
            counts.failed_skipped += 1
            continue
        why = store.verify_record(rec)
        if why is not None:
            counts.refused.append(f"{rec.key} ({job_dir.name}): {why}")
            continue
        target = dest / "runs" / job_dir.name
        if finished_or_why(target) is None:
            counts.kept += 1
            continue
        staged = dest / STAGING / job_dir.name
        staged.parent.mkdir(parents=True, exist_ok=True)
        shutil.copytree(job_dir, staged, ignore=shutil.ignore_patterns(f".*{TMP_SUFFIX}"))
        why = finished_or_why(staged)  # the copy itself: the source may be written meanwhile
        if why is not None:
            shutil.rmtree(staged)
            counts.refused.append(f"{rec.key} ({job_dir.name}): {why} (changed while copied)")
            continue
        if target.exists():  # a failed, partial or unverifiable job: replaced whole
            shutil.rmtree(target)
        os.replace(staged, target)
        counts.jobs += 1


def _copy_missing_facts(src: Path, dest: Path) -> int:
    """Copy the scenario facts of the problems ``dest`` has no facts for, and the bound
    keys of those it has (:func:`_adopt_bound_keys`, :func:`_merge_world_keys`).

    Facts are read by problem (:func:`uavbench.store.problem_key` of their spec), not by
    file name: a problem the destination has under another label (``calm`` and
    ``paper``, say) is skipped, so each problem keeps one facts file."""
    known = {
        store.problem_key(store.read_scenario_facts_file(p)["spec"]): p
        for p in sorted((dest / store.SCENARIOS).glob("*.json"))
    }
    copied = 0
    for path in sorted((src / store.SCENARIOS).glob("*.json")):
        facts = store.read_scenario_facts_file(path)
        key = store.problem_key(facts["spec"])
        if key in known:
            copied += _adopt_bound_keys(facts, known[key]) or _merge_world_keys(facts, known[key])
            continue
        copied += _copy_missing(path.parent, dest / store.SCENARIOS, path.name)
        known[key] = dest / store.SCENARIOS / path.name
    return copied


def _adopt_bound_keys(facts: dict, dest_path: Path) -> int:
    """Replace the destination's facts of a problem by ``facts`` when they key no bound
    (written by a ``--no-bounds`` run) and ``facts`` does, for the same scenario: the
    merged store then finds the bounds it merged; 1 when the file was rewritten, else 0."""
    mine = store.read_scenario_facts_file(dest_path)
    if any(k in mine for k in ("bound_version", "bound_key", "bound_keys")):
        return 0
    if "bound_version" not in facts or mine.get("scenario_hash") != facts.get("scenario_hash"):
        return 0
    adopted = {**facts, "label": mine.get("label", facts.get("label"))}  # its own label stays
    store.write_scenario_facts(dest_path.parent.parent, dest_path.stem, adopted)  # root/scenarios
    return 1


SAME_BOUNDS = ("scenario_hash", "bound_version", "bound_settings")
"""What two facts of one problem must share for their bound keys to be of one kind."""


def _merge_world_keys(facts: dict, dest_path: Path) -> int:
    """Add to the destination's facts of a world that depends on the seed the world seeds'
    bound keys (``bound_keys``) that ``facts`` has and they lack, when both are of the same
    scenario, bound code and settings; 1 when the file was rewritten, else 0."""
    mine = store.read_scenario_facts_file(dest_path)
    theirs, keys = facts.get("bound_keys", {}), mine.get("bound_keys")
    if keys is None or any(mine.get(k) != facts.get(k) for k in SAME_BOUNDS):
        return 0
    if set(theirs) <= set(keys):
        return 0
    merged = {**theirs, **keys}
    mine["bound_keys"] = {s: merged[s] for s in sorted(merged, key=int)}
    store.write_scenario_facts(dest_path.parent.parent, dest_path.stem, mine)  # root/scenarios
    return 1


def _copy_missing(src: Path, dest: Path, pattern: str) -> int:
    """Copy the files of ``src`` matching ``pattern`` that ``dest`` lacks; returns how many."""
    if not src.is_dir():
        return 0
    copied = 0
    for path in sorted(src.glob(pattern)):
        target = dest / path.name
        if not path.is_file() or path.name.startswith(".") or target.exists():
            continue
        dest.mkdir(parents=True, exist_ok=True)
        with open(path, "rb") as src_fh, atomic_open(target, "wb") as fh:
            shutil.copyfileobj(src_fh, fh)
        copied += 1
    return copied
