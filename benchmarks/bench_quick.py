"""How quick is the quick profile? ``python -m uavbench run-all`` on a fresh store, as a
newcomer runs it, timed from the outside: the wall time to its first finished job and to
its end, and where the CPU went (the jobs' own wall times by method, and the bounds).

The README's Quick start states what this prints on an idle 2-core machine; the target
(issue 30) is at most 5 minutes and a first result within 30 s.

    python benchmarks/bench_quick.py                      # the quick profile, all cores
    python benchmarks/bench_quick.py --keep /tmp/quick    # keep the store (to compare)
    python benchmarks/bench_quick.py --profile ../tests/data/tiny-profile.yaml --jobs 1
    python benchmarks/bench_quick.py --compare /tmp/quick  # the same numbers as that store?

The store is a temporary folder (deleted at the end unless ``--keep``); the run writes no
report (``--no-report``: the report's own time is printed separately with ``--report``).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

from uavbench import store


def run_all(out: Path, profile: str, jobs: int | None) -> dict:
    """Run ``run-all`` into ``out``; returns its exit code, the seconds to the first
    ``done`` line and to its end, and every line it printed."""
    cmd = [sys.executable, "-m", "uavbench", "run-all", "--profile", profile, "--out", str(out)]
    cmd += ["--no-progress", "--no-report"] + (["--jobs", str(jobs)] if jobs else [])
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    t0 = time.monotonic()
    first, lines = None, []
    with subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env
    ) as proc:
        for line in proc.stdout:
            lines.append(line.rstrip("\n"))
            if first is None and line.startswith("done "):
                first = time.monotonic() - t0
    return {
        "rc": proc.returncode,
        "first_s": first,
        "total_s": time.monotonic() - t0,
        "lines": lines,
    }


def cpu_split(out: Path) -> dict[str, float]:
    """The jobs' wall time summed by method label, s (each job runs on one core)."""
    by_label: dict[str, float] = defaultdict(float)
    for rec in store.load_records(out):
        by_label[rec.job["label"]] += rec.wall_s or 0.0
    return dict(by_label)


def compare(out: Path, other: Path) -> list[str]:
    """Every record of ``out`` against the same job's record in ``other``: the metrics,
    per-slot arrays, final rates and the plan arrays must be identical (timings aside).
    Returns one line per difference (empty: bit for bit the same)."""
    from uavbench.runner import plan_digest, record_fingerprint

    theirs = {r.key: r for r in store.load_records(other)}
    problems = []
    for rec in store.load_records(out):
        old = theirs.pop(rec.key, None)
        if old is None:
            problems.append(f"{rec.key}: not in {other}")
            continue
        mine, was = record_fingerprint(rec), record_fingerprint(old)
        changed = [k for k, v in mine.items() if v != was[k]]
        if changed:
            problems.append(f"{rec.key}: {', '.join(changed)} differ")
        elif plan_digest(rec.path) != plan_digest(old.path):
            problems.append(f"{rec.key}: the plan differs")
    problems += [f"{key}: only in {other}" for key in sorted(theirs)]
    return problems


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--profile", default="quick", help="profile name or YAML (default quick)")
    ap.add_argument("--jobs", type=int, help="parallel jobs (default: run-all's, the cores)")
    ap.add_argument("--keep", type=Path, help="keep the store in this (new) folder")
    ap.add_argument("--report", action="store_true", help="then time the report too")
    ap.add_argument(
        "--compare",
        type=Path,
        metavar="STORE",
        help="then check every record against the same job's in STORE (an earlier run, "
        "another commit): results and plans bit for bit, timings aside",
    )
    args = ap.parse_args()
    if args.keep is not None and args.keep.exists():
        ap.error(f"--keep {args.keep}: exists; give a new folder")
    tmp = Path(tempfile.mkdtemp(prefix="bench-quick-"))
    out = tmp / "store"
    try:
        found = run_all(out, args.profile, args.jobs)
        tail = "\n".join(found["lines"][-3:])
        if found["rc"] != 0:
            print(f"run-all exited with {found['rc']}:\n{tail}", file=sys.stderr)
        print(f"profile {args.profile}, {os.cpu_count()} core(s), --jobs {args.jobs or 'default'}")
        print(f"first finished job after {found['first_s']:.1f} s")
        print(f"run-all wall time: {found['total_s']:.1f} s")
        print(f"its summary: {found['lines'][-1] if found['lines'] else '(none)'}")
        split = cpu_split(out)
        total = sum(split.values())
        print(f"job CPU (sum of job wall times): {total:.0f} s")
        for label, secs in sorted(split.items(), key=lambda kv: -kv[1]):
            print(f"  {label:16s} {secs:8.1f} s  {100 * secs / max(total, 1e-9):5.1f} %")
        if args.report:
            from uavbench.report.build import build_report

            t0 = time.perf_counter()
            build_report(out)
            print(f"report: {time.perf_counter() - t0:.1f} s")
        if args.compare is not None:
            problems = compare(out, args.compare)
            print(f"against {args.compare}: {len(problems)} difference(s)")
            for line in problems[:20]:
                print(f"  {line}")
            found["rc"] = found["rc"] or (1 if problems else 0)
        if args.keep is not None:
            shutil.copytree(out, args.keep)
            print(f"store kept in {args.keep}")
        return found["rc"]
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
