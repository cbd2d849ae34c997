"""Is a job's record finished and current? A record counts as finished when it is ok and
verifies (:func:`uavbench.store.verify_record`: its files, seal and job), its scenario
still loads to the content hash it ran on, and its method's settings still resolve to
those it ran with. The runner asks before it runs a job, ``merge`` before it copies one,
the report before it publishes one."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path
from types import SimpleNamespace
from typing import TYPE_CHECKING

from . import store
from .registry import get_method
from .settings import as_dict, changed_fields, json_form

if TYPE_CHECKING:
    from .jobs import Job


def finished_or_why(
    job_dir: Path, job: Job | None = None, hashes: dict | None = None
) -> str | None:
    """None for a job whose record is ok and verifies (:func:`store.verify_record`), else
    why it must run: "not run", "failed before", what is wrong with its files, or (given
    the ``job``) that it is not this job's record, that its scenario changed since it ran
    (its content hash), or that its method's resolved settings are no longer those it ran
    with. ``hashes`` caches the scenarios' hashes over many calls
    (:func:`current_scenario_hash`)."""
    try:
        rec = store.read_record(job_dir)
    except store.StoreError as exc:
        return str(exc)
    if rec is None:
        return "not run"
    if not rec.ok:
        return "failed before"
    why = store.verify_record(rec)  # also: the record is its folder's job's
    if why is not None or job is None:
        return why
    ran_on = (rec.provenance or {}).get("scenario_hash")
    now = current_scenario_hash(job, {} if hashes is None else hashes)
    if ran_on and now and ran_on != now:
        return f"its scenario changed since it ran (hash {ran_on[:12]} -> {now[:12]})"
    return stale_settings(rec, job)


def current_scenario_hash(job: Job, cache: dict) -> str | None:
    """The content hash of the job's scenario as it loads today (None when it does not
    load: the job records that error when it runs); ``cache`` maps problem keys to it."""
    key = store.problem_key(asdict(job))
    if key not in cache:
        try:
            cache[key] = job.load_scenario().hash
        except (ValueError, OSError):
            cache[key] = None
    return cache[key]


def stale_settings(rec: store.Record, job: Job) -> str | None:
    """Why a finished record is stale: the settings its job resolves to today (its
    method's budget in this code, or a re-tuned budget) differ from those the record ran
    with, e.g. a budget value changed in a method's spec. The job hash covers the job's
    definition (method, budget name, config), not what a named budget holds, so this is
    what re-runs such a job. A setting added after the record was written counts as
    unchanged at its default (the record ran before it existed, i.e. without it). None
    when they agree, or for a record without settings."""
    ran = (rec.stats or {}).get("settings")
    if ran is None:
        return None
    try:
        spec = get_method(job.method)
        now = as_dict(spec.resolve_budget(job.budget, job.config))
        defaults = as_dict(spec.settings_type())
    except ValueError:  # validate_jobs reports a job that no longer resolves
        return None
    changed = changed_fields(ran, now, defaults)
    if not changed:
        return None
    ran, now = json_form(ran), json_form(now)
    first = changed[0]
    return (
        f"its settings changed since it ran ({len(changed)} field(s), e.g. {first}: "
        f"{ran.get(first)!r} -> {now.get(first)!r})"
    )


def stale_record(rec: store.Record) -> str | None:
    """:func:`stale_settings` of a record against the job it records (method, budget and
    config as it ran): what the report asks of a store it did not run."""
    job = SimpleNamespace(
        method=rec.job["method"], budget=rec.job.get("budget"), config=rec.job.get("config")
    )
    return stale_settings(rec, job)
