"""Merging stores filled apart (uavbench/merge.py): the merged store is what one run-all
of every job writes; unverifiable jobs are refused; the destination is locked."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest

from uavbench import store
from uavbench.cli import main
from uavbench.merge import STAGING, merge_stores
from uavbench.runner import record_fingerprint

PROFILE = (
    "name: split\nbudget: quick\nseeds: [0, 1]\n"
    "experiments: [{name: main, bounds: true, methods: [hover, loiter], scenarios: [tiny]}]\n"
)


def run_all(profile, out, *extra):
    base = ["run-all", "--profile", str(profile), "--out", str(out), "--no-progress"]
    assert main([*base, "--no-report", "--jobs", "1", *extra]) == 0


@pytest.fixture(scope="module")
def stores(tmp_path_factory):
    """The same profile run whole, and in two seed slices into two stores."""
    root = tmp_path_factory.mktemp("merge")
    profile = root / "split.yaml"
    profile.write_text(PROFILE)
    run_all(profile, root / "whole")
    run_all(profile, root / "a", "--seeds", "0")
    run_all(profile, root / "b", "--seeds", "1")
    return root, profile


def fingerprints(root):
    return {r.path.name: record_fingerprint(r) for r in store.load_records(root)}


def test_merged_slices_equal_one_whole_run(stores, tmp_path, capsys):
    root, profile = stores
    merged = tmp_path / "merged"
    assert main(["merge", str(merged), str(root / "a"), str(root / "b")]) == 0
    assert "merged into" in capsys.readouterr().out
    assert fingerprints(merged) == fingerprints(root / "whole")
    assert store.read_references(merged).keys() == store.read_references(root / "whole").keys()
    assert len(store.read_scenario_facts(merged)) == 1
    assert not (merged / STAGING).exists()
    capsys.readouterr()
    run_all(profile, merged)  # nothing left to run: every job is found finished
    assert "4 finished job(s) found" in capsys.readouterr().out
    again = merge_stores(merged, [root / "a"])  # merging twice copies nothing
    assert (again.jobs, again.kept, again.bounds, again.scenarios) == (0, 2, 0, 0)


def test_an_unverifiable_job_is_refused_and_not_copied(stores, tmp_path, capsys):
    root, _ = stores
    src = tmp_path / "src"
    shutil.copytree(root / "a", src)
    job_dir = next(d for d in (src / "runs").iterdir() if "hover" in d.name)
    record = json.loads((job_dir / store.RECORD).read_text())
    record["metrics"]["ee"] *= 1.01  # an edited result
    (job_dir / store.RECORD).write_text(json.dumps(record))
    dest = tmp_path / "dest"
    assert main(["merge", str(dest), str(src)]) == 1
    captured = capsys.readouterr()
    assert "1 refused" in captured.out and "metrics were edited" in captured.err
    assert not (dest / "runs" / job_dir.name).exists()
    assert len(fingerprints(dest)) == 1  # the loiter job came over


def test_a_failed_destination_job_is_replaced_and_a_finished_one_kept(stores, tmp_path):
    root, _ = stores
    dest = tmp_path / "dest"
    shutil.copytree(root / "a", dest)
    failed, kept = sorted((dest / "runs").iterdir())
    record = json.loads((failed / store.RECORD).read_text())
    record["status"] = "failed"
    (failed / store.RECORD).write_text(json.dumps(record))
    counts = merge_stores(dest, [root / "a"])
    assert (counts.jobs, counts.kept) == (1, 1)
    assert fingerprints(dest) == fingerprints(root / "a")


def test_bad_merges_are_one_line_errors(stores, tmp_path, capsys):
    root, _ = stores
    assert main(["merge", str(tmp_path / "d"), str(tmp_path / "nowhere")]) == 2
    assert "no results store here" in capsys.readouterr().err
    assert main(["merge", str(root / "a"), str(root / "a")]) == 2
    assert "cannot be merged into itself" in capsys.readouterr().err
    busy = tmp_path / "busy"
    holder = subprocess.Popen(  # another process: a lock is re-entrant in its own
        [
            sys.executable,
            "-c",
            "import sys; from pathlib import Path; from uavbench import store\n"
            f"with store.locked(Path({str(busy)!r})):\n"
            "    print('held', flush=True); sys.stdin.readline()",  # held until told
        ],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        assert main(["merge", str(busy), str(root / "a")]) == 2
    finally:
        holder.kill()
        holder.wait(timeout=30)
    assert "in use by another run-all" in capsys.readouterr().err


def test_facts_of_a_problem_the_destination_has_under_another_label_are_skipped(stores, tmp_path):
    root, _ = stores
    src, dest = tmp_path / "src", tmp_path / "dest"
    shutil.copytree(root / "a", src)
    shutil.copytree(root / "a", dest)
    (facts_file,) = (src / store.SCENARIOS).glob("*.json")
    facts_file.rename(facts_file.with_name("other-label-" + facts_file.name))
    assert merge_stores(dest, [src]).scenarios == 0  # same problem, another file name
    assert len(store.read_scenario_facts(dest)) == 1
    facts = json.loads(next((src / store.SCENARIOS).glob("*.json")).read_text())
    facts["spec"]["user_seed"] = 12345  # another problem: copied
    (src / store.SCENARIOS / "new.json").write_text(json.dumps(facts))
    assert merge_stores(dest, [src]).scenarios == 1
    assert len(store.read_scenario_facts(dest)) == 2


def test_unreadable_source_facts_are_a_one_line_error(stores, tmp_path, capsys):
    root, _ = stores
    src = tmp_path / "src"
    shutil.copytree(root / "a", src)
    (src / store.SCENARIOS / "broken.json").write_text("{not json")
    assert main(["merge", str(tmp_path / "dest"), str(src)]) == 2
    assert "unreadable scenario facts" in capsys.readouterr().err


def test_tuned_budget_files_are_merged_and_disagreeing_ones_refused(stores, tmp_path):
    """A merge of a store with `budget: tuned` jobs used to leave the tuned files behind:
    the merged store then lacked its Tuning section and would tune again."""
    import json as _json

    root, _ = stores
    src = tmp_path / "src"
    shutil.copytree(root / "a", src)
    content = {"version": 1, "method": "gpso", "settings": {"w": 0.5}, "best": {"params": {}}}
    (src / "tuned").mkdir()
    (src / "tuned" / "gpso.json").write_text(_json.dumps(content))
    dest = tmp_path / "dest"
    counts = merge_stores(dest, [src])
    assert counts.tuned == 1
    assert _json.loads((dest / "tuned" / "gpso.json").read_text()) == content
    other = tmp_path / "other"
    shutil.copytree(src, other)
    (other / "tuned" / "gpso.json").write_text(_json.dumps({**content, "settings": {"w": 0.9}}))
    with pytest.raises(store.StoreError, match="hold other tuned settings for gpso"):
        merge_stores(tmp_path / "dest2", [src, other])
    assert not (tmp_path / "dest2" / "runs").exists()  # refused before anything is copied


SHARDED = (
    "name: shards\nbudget: quick\nseeds: [0, 1]\n"
    "experiments: [{name: main, bounds: true, methods: [hover, loiter, gpso], "
    "scenarios: [tiny]}]\n"
)


def test_shards_merged_equal_one_whole_run(tmp_path, capsys):
    """run-all --shard 1/2 and 2/2 split the jobs without overlap, compute the one bound
    once, and merge into what one run-all writes."""
    profile = tmp_path / "shards.yaml"
    profile.write_text(SHARDED)
    run_all(profile, tmp_path / "whole")
    run_all(profile, tmp_path / "s1", "--shard", "1/2")
    run_all(profile, tmp_path / "s2", "--shard", "2/2")
    parts = [set(fingerprints(tmp_path / s)) for s in ("s1", "s2")]
    assert parts[0] and parts[1] and not parts[0] & parts[1]
    assert parts[0] | parts[1] == set(fingerprints(tmp_path / "whole"))
    bounds = [len(store.read_references(tmp_path / s)) for s in ("s1", "s2")]
    assert sorted(bounds) == [0, 1]  # the bound is computed by one shard only
    merged = tmp_path / "merged"
    assert main(["merge", str(merged), str(tmp_path / "s1"), str(tmp_path / "s2")]) == 0
    assert fingerprints(merged) == fingerprints(tmp_path / "whole")
    assert store.read_references(merged).keys() == store.read_references(tmp_path / "whole").keys()


def test_shards_keep_a_policy_or_a_solve_together_and_are_deterministic():
    from uavbench.jobs import expand_jobs, load_profile
    from uavbench.shards import select_shard, shard_group

    jobs, _ = expand_jobs(load_profile("paper"))
    split = [select_shard(jobs, k, 3) for k in (1, 2, 3)]
    keys = [[j.key for j in mine] for mine, _ in split]
    assert sum(map(len, keys)) == len(jobs) and len(set().union(*map(set, keys))) == len(jobs)
    assert keys == [[j.key for j in select_shard(jobs, k, 3)[0]] for k in (1, 2, 3)]
    home = {}
    for k, (mine, _) in enumerate(split):
        for job in mine:
            assert home.setdefault(shard_group(job), k) == k  # a group is on one shard
    owners = [problems for _, problems in split]
    assert not (owners[0] & owners[1]) and not (owners[1] & owners[2])
    strong = [j for j in jobs if j.method == "matd3-strong" and j.seed == 0]
    assert len({shard_group(j) for j in strong if j.scenario == "paper"}) < len(strong)


@pytest.mark.parametrize("text", ["0/2", "3/2", "1/0", "a/b", "1", "1/2/3", ""])
def test_a_bad_shard_is_one_line(tmp_path, capsys, text):
    profile = tmp_path / "shards.yaml"
    profile.write_text(SHARDED)
    args = ["run-all", "--profile", str(profile), "--out", str(tmp_path / "s"), "--shard", text]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert "--shard" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "s").exists()


def test_facts_without_bounds_take_the_bound_keys_of_the_merged_store(stores, tmp_path):
    """A --no-bounds run's facts key no bound; merging a store whose facts do (the same
    scenario) gives the destination those keys, so the merged bounds are found."""
    root, _ = stores
    src, dest = tmp_path / "src", tmp_path / "dest"
    shutil.copytree(root / "a", src)
    shutil.copytree(root / "a", dest)
    (dest_file,) = (dest / store.SCENARIOS).glob("*.json")
    keyed = json.loads(dest_file.read_text())
    bare = {k: v for k, v in keyed.items() if not k.startswith("bound_")}
    assert "bound_key" in keyed and "bound_key" not in bare
    dest_file.write_text(json.dumps(bare))
    dest_file.write_text(json.dumps({**bare, "label": "mine"}))
    assert merge_stores(dest, [src]).scenarios == 1
    assert json.loads(dest_file.read_text()) == {**keyed, "label": "mine"}  # its label stays
    assert merge_stores(dest, [src]).scenarios == 0  # keyed now: kept as it is
    other = {**keyed, "scenario_hash": "another"}
    dest_file.write_text(json.dumps(bare))
    (next((src / store.SCENARIOS).glob("*.json"))).write_text(json.dumps(other))
    assert merge_stores(dest, [src]).scenarios == 0  # another scenario: not adopted
