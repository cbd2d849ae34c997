"""Compute the certified EE bounds (and the loiter power sweep) of a profile's problems and
write them where the package ships them, ``uavbench/data/bounds/<key>.json``.

A run-all copies a shipped file into its store instead of computing the bound, when the
problem's bound key (:func:`uavbench.references.bound_key`: the users, threats, system
parameters, TAKM start, bound settings and ``BOUND_VERSION``) is that file's. So a
changed scenario or bound code finds no shipped file and computes its bound as before;
`tests/test_shipped_bounds.py` fails until this script is run again, and checks one
shipped file against a fresh computation.

    python scripts/ship_bounds.py                  # the quick profile's problems (~7 min, 2 cores)
    python scripts/ship_bounds.py --profile paper --jobs 2
    python scripts/ship_bounds.py --out DIR        # write elsewhere (the tree is left alone)

Problems whose file already ships are skipped (``--recompute`` computes them again). Old
files that no profile named here needs are left in place; `--prune` removes the shipped
files that are not current for any problem of the profiles given.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from uavbench import store
from uavbench.atomic import atomic_write_text
from uavbench.jobs import bound_experiments, expand_jobs, load_profile
from uavbench.references import SHIPPED_DIR, shipped_references
from uavbench.runner import record_scenarios, run_bound_task

REPO = Path(__file__).resolve().parents[1]
DEFAULT_OUT = REPO / "uavbench" / SHIPPED_DIR


def bound_tasks(profile_names: list[str], scratch: Path, recompute: bool) -> list:
    """The bound tasks of the profiles' experiments with ``bounds: true``, less those whose
    key ships already (unless ``recompute``)."""
    tasks, seen = [], set()
    for name in profile_names:
        profile = load_profile(name)
        jobs, _ = expand_jobs(profile)
        for task in record_scenarios(jobs, scratch, bound_experiments(profile), use_shipped=False):
            if task.key not in seen:
                seen.add(task.key)
                tasks.append(task)
    shipped = shipped_references()
    return [t for t in tasks if recompute or t.key not in shipped]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--profile", action="append", help="profile name or file (default: quick)")
    ap.add_argument("--jobs", type=int, default=2, help="bound tasks at once (default 2)")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"default {DEFAULT_OUT}")
    ap.add_argument("--recompute", action="store_true", help="recompute shipped files too")
    ap.add_argument("--prune", action="store_true", help="remove shipped files no problem uses")
    args = ap.parse_args(argv)
    if args.jobs < 1:
        print(f"ship_bounds: --jobs must be >= 1, got {args.jobs}", file=sys.stderr)
        return 2
    profiles = args.profile or ["quick"]
    with tempfile.TemporaryDirectory() as tmp:
        scratch = Path(tmp)
        tasks = bound_tasks(profiles, scratch, args.recompute)
        wanted = {t.key for t in bound_tasks(profiles, scratch, recompute=True)}
        print(f"{len(tasks)} bound task(s) to compute: {', '.join(t.name for t in tasks)}")
        t0 = time.perf_counter()
        failed = 0
        with ProcessPoolExecutor(max_workers=min(args.jobs, max(1, len(tasks)))) as pool:
            futures = [pool.submit(run_bound_task, task, scratch) for task in tasks]
            for task, fut in zip(tasks, futures, strict=True):
                summary = fut.result()
                if summary["status"] != "ok":
                    failed += 1
                    print(f"FAILED {task.name}: {summary['error']}", file=sys.stderr)
                    continue
                print(
                    f"done   {task.name}: {summary['bound'] / 1e6:.4f} Mbit/J "
                    f"({summary['wall_s']:.0f} s)"
                )
        args.out.mkdir(parents=True, exist_ok=True)
        for key, refs in store.read_references(scratch).items():
            text = json.dumps(store.to_jsonable(refs), indent=1)
            atomic_write_text(args.out / f"{key}.json", text)
            print(f"wrote  {args.out / (key + '.json')}")
    if args.prune:
        for path in sorted(args.out.glob("*.json")):
            if path.stem not in wanted:
                path.unlink()
                print(f"pruned {path}")
    print(f"{len(tasks) - failed} bound(s) in {time.perf_counter() - t0:.0f} s")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
