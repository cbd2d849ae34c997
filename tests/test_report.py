"""The report: numbers equal re-scored stored plans, LaTeX is well formed, figures exist."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

import uavbench as ub
from uavbench import store
from uavbench.report import tables
from uavbench.report.build import build_report
from uavbench.runner import bound_experiments, expand_jobs, load_profile, run_jobs

TINY_PROFILE = Path(__file__).parent / "data" / "tiny-profile.yaml"


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    root = tmp_path_factory.mktemp("store")
    profile = load_profile(TINY_PROFILE)
    jobs, _ = expand_jobs(profile)
    run_jobs(
        jobs,
        root,
        n_workers=2,
        progress=False,
        log=lambda *_: None,
        bound_experiments=bound_experiments(profile),
    )
    build_report(root, pdf=True)
    return root


def test_report_numbers_equal_rescored_plans(results):
    records = store.load_records(results)
    for rec in records:
        job = rec.job
        sc = ub.load_scenario(
            job["scenario"], user_seed=job["user_seed"], overrides=job["overrides"]
        )
        m = ub.evaluate(sc, ub.Plan.load(rec.path / store.PLAN))
        assert rec.metrics == m.summary(), rec.key
        np.testing.assert_array_equal(rec.per_slot["ee"], m.ee_per_slot)
    table = tables.ee_table(records)
    md = (results / "REPORT.md").read_text()
    for (exp, label, scen), recs in tables.group_records(records).items():
        mean = np.mean(
            [
                ub.evaluate(
                    ub.load_scenario(
                        r.job["scenario"],
                        user_seed=r.job["user_seed"],
                        overrides=r.job["overrides"],
                    ),
                    ub.Plan.load(r.path / store.PLAN),
                ).ee
                for r in recs
            ]
        )
        row = table[(table.method == label) & (table.scenario == scen)].iloc[0]
        shown = float(row["EE (Mbit/J) [95% CI] (n)"].split()[0])
        assert shown == pytest.approx(mean / 1e6, abs=5e-4), (label, scen)
        assert f"| {exp} | {label} | {scen} |" in md


def test_latex_is_well_formed(results):
    tex_files = [results / "tables.tex", *sorted((results / "tables").glob("*.tex"))]
    assert (
        len(tex_files) == 9
    )  # tables.tex + ee, gap, iqm, 2 x improvement, violations, operations, paper
    for path in tex_files:
        text = path.read_text()
        begins = re.findall(r"\\begin\{(\w+)\}", text)
        ends = re.findall(r"\\end\{(\w+)\}", text)
        assert sorted(begins) == sorted(ends), path
        assert "\\toprule" in text and "\\bottomrule" in text, path
        # every underscore is escaped (the labels such as tab:ee have none)
        assert not re.search(r"(?<!\\)_", text), path
        assert text.count("{") == text.count("}"), path


def test_every_figure_is_written_and_non_empty(results):
    figs = sorted((results / "figures").iterdir())
    names = {p.name for p in figs}
    assert any(n.startswith("trajectories__") and n.endswith(".png") for n in names)
    assert any(n.startswith("rates__") for n in names)
    assert any(n.startswith("ee_per_slot__") for n in names)
    assert any(n.endswith(".pdf") for n in names)
    assert "sweep__reward-ablation.png" in names
    for p in figs:
        assert p.stat().st_size > 1000, p
    md = (results / "REPORT.md").read_text()
    for p in figs:
        if p.suffix == ".png":
            assert f"figures/{p.name}" in md


def test_bootstrap_ci_brackets_the_mean():
    mean, lo, hi = tables.mean_ci([4.0e6, 4.2e6, 4.4e6, 4.1e6])
    assert lo <= mean <= hi and lo < hi
    assert tables.mean_ci([5.0])[1] != tables.mean_ci([5.0])[1]  # NaN: no CI for one seed
    assert tables.mean_ci([3.0, 3.0]) == (3.0, 3.0, 3.0)


def test_paper_table_lists_every_published_ee(results):
    df = tables.paper_table(store.load_records(results))
    ref = tables.paper_reference()["ee_bit_per_joule"]
    n_unseen = len(ref["matd3_test_unseen_users"])
    assert len(df) == len(tables.PAPER_ROWS) + n_unseen
    assert (df["suite"] == "not run").all()  # no learner or PSO in the tiny profile


def test_report_of_an_empty_dir_is_a_clear_error(tmp_path):
    with pytest.raises(store.StoreError, match="no results store"):
        build_report(tmp_path)


def _fake(method, init, scen, ee, exp="main"):
    job = {"experiment": exp, "method": method, "label": method, "scenario_label": scen}
    return store.Record(
        job=job,
        key="k",
        config_hash="h",
        status="ok",
        metrics={"ee": ee},
        stats={"settings": {"init": "takm" if init is None else init}},
    )


def test_paper_table_matches_learners_by_init():
    records = [
        _fake("matd3", None, "paper", 5.0e6),
        _fake("matd3", "ckm", "paper", 4.0e6),
        _fake("matd3", "takm", "paper-u10", 3.0e6, exp="unseen-users"),
    ]
    df = tables.paper_table(records).set_index("quantity")
    assert df.loc["MATD3 + TAKM test, same users (rng 1): EE (Mbit/J)", "suite"] == "5.000"
    assert df.loc["MATD3 + CKM: EE (Mbit/J)", "suite"] == "4.000"
    assert df.loc["MATD3 + CKM: EE (Mbit/J)", "ratio"] == f"{4.0e6 / 4.45e6:.2f}"
    assert df.loc["MATD3 test, unseen users (rng 10): EE (Mbit/J)", "suite"] == "3.000"
    assert df.loc["MATD3 + random pre-placement: EE (Mbit/J)", "suite"] == "not run"


def test_report_reads_the_deployment_from_the_records(results, monkeypatch):
    import importlib

    def no_deploy(*args, **kwargs):
        raise AssertionError("the report must not re-run the deployment")

    # import every module before patching any: a module first imported while deploy is
    # patched would bind the patch as its own original, and keep it after the test
    modules = [
        importlib.import_module(m) for m in ("uavbench.deploy", "uavbench.methods", "uavbench.env")
    ]
    for module in modules:
        monkeypatch.setattr(module, "deploy", no_deploy)
    build_report(results)
    for rec in store.load_records(results):
        if rec.ok:
            assert rec.deployment["n_uavs"] == rec.dims["n_uavs"] == len(rec.users_per_uav_final)
            assert rec.dims["n_threats"] == len(rec.deployment["threat_distance_m"][0])
            assert rec.dims["kmeans_iterations"] == rec.deployment["kmeans_iterations"] >= 1


def test_report_shows_bounds_gap_and_power_sweep(results):
    """The main experiment asks for bounds: both of its problems get a stored bound, the EE
    table its columns, the gap table a row each, and the power sweep a figure."""
    refs = store.read_references(results)
    assert len(refs) == 2
    records = store.load_records(results)
    md = (results / "REPORT.md").read_text()
    assert "## Optimality gap" in md
    assert (results / "figures" / "power_sweep.png").stat().st_size > 0
    for ref in refs.values():
        reach = ref["bounds"]["reachable"]["value"]
        for r in records:
            if r.job["scenario_label"] == ref["label"]:
                assert r.metrics["ee"] <= reach, r.key
        assert ref["power_sweep"]["fractions"][-1] == 1.0
    table = tables.ee_table(records, _references(results)).set_index("method")
    main = table[table.experiment == "main"]
    assert (main["bound (Mbit/J)"] != "-").all()
    assert (main["certified"] == "2/2").all()  # hover and loiter: feasible, from the start
    ablation = table[table.experiment == "reward-ablation"]
    assert (ablation["bound (Mbit/J)"] == "-").all()  # not asked for


def _references(root):
    from uavbench.report.build import _references as refs

    return refs(root)[0]


def test_tables_compile_in_a_two_column_page_without_overfull_boxes(results, tmp_path):
    """pdflatex, booktabs and adjustbox: tables.tex inside a minimal two-column document
    compiles with no error and no overfull box. Skipped, with the reason, without TeX."""
    import shutil
    import subprocess

    if shutil.which("pdflatex") is None:
        pytest.skip("pdflatex is not installed (apt-get install texlive-latex-extra)")
    doc = tmp_path / "doc.tex"
    doc.write_text(
        "\\documentclass[twocolumn]{article}\n"
        f"{tables.LATEX_PREAMBLE}\n"
        "\\begin{document}\n"
        f"\\input{{{results / 'tables.tex'}}}\n"
        "\\end{document}\n"
    )
    out = subprocess.run(
        ["pdflatex", "-interaction=nonstopmode", "-halt-on-error", doc.name],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    log = (tmp_path / "doc.log").read_text(errors="replace")
    if "File `adjustbox.sty' not found" in log or "File `booktabs.sty' not found" in log:
        pytest.skip("booktabs or adjustbox is missing (apt-get install texlive-latex-extra)")
    assert out.returncode == 0, log[-2000:]
    assert "Overfull \\hbox" not in log, [line for line in log.splitlines() if "Overfull" in line]
    assert (tmp_path / "doc.pdf").stat().st_size > 1000


def test_numeric_columns_are_right_aligned():
    import pandas as pd

    df = pd.DataFrame(
        {
            "method": ["a", "b"],
            "x (s)": ["1.5", "-"],
            "EE [95% CI] (n)": ["5.461 [5.434, 5.483] (n=5)", "4.2 (n=1)"],
            "rank": ["6*", "infeasible"],
            "feasible": ["2/5", "0/1"],
            "note": ["2 [1, 3] ok", "4"],
            "P(X > Y)": ["1.2e+03", "-"],
        }
    )
    tex = tables.to_latex(df, "c", "tab:c")
    assert "\\begin{tabular}{lrrrrlr}" in tex  # intervals, ranks and counts are numbers
    assert "P(X $>$ Y)" in tex
    assert "\\begin{table*}" in tex and "max width=\\textwidth" in tex


def test_html_page_is_self_contained(results):
    page = (results / "index.html").read_text()
    assert "http://" not in page and "https://" not in page  # no network
    srcs = re.findall(r'<img src="([^"]+)"', page)
    pngs = sorted((results / "figures").glob("*.png"))
    assert len(srcs) == len(pngs) > 0
    assert all((results / s).is_file() for s in srcs)
    tex = list((results / "tables").glob("*.tex"))
    assert page.count("<table") == page.count('sortable">') == len(tex) == 8  # every table
    assert (results / "index.html").stat().st_mtime <= (results / "REPORT.md").stat().st_mtime


def test_html_page_in_a_real_browser(results, tmp_path):
    """Headless Chromium loads the page: no console error, every figure decodes, and a
    screenshot is taken. Skipped, with the reason, without Chromium."""
    import shutil
    import subprocess

    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        pytest.skip("chromium is not installed (apt-get install chromium)")
    url = (results / "index.html").resolve().as_uri()
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--virtual-time-budget=5000"]
    dom = subprocess.run(
        [browser, *flags, "--enable-logging=stderr", "--v=0", "--dump-dom", url],
        capture_output=True,
        text=True,
        timeout=120,
    )
    n_png = len(list((results / "figures").glob("*.png")))
    assert f'data-figures="ok {n_png}"' in dom.stdout, dom.stdout[-500:]
    console = [line for line in dom.stderr.splitlines() if "CONSOLE" in line]
    assert not [line for line in console if "Uncaught" in line or "ERROR" in line], console
    shot = tmp_path / "page.png"
    subprocess.run(
        [browser, *flags, f"--screenshot={shot}", "--window-size=1280,2000", url],
        capture_output=True,
        timeout=120,
    )
    assert shot.stat().st_size > 10_000


def test_learning_curve_groups_drop_only_the_seed():
    from uavbench.report.figures import _without_seed

    assert _without_seed("matd3-takm/paper-u4/s3") == "matd3-takm/paper-u4"
    assert _without_seed("matd3/paper") == "matd3/paper"  # no seed part: the name itself
    assert _without_seed("single") == "single"


def test_provenance_names_every_commit_of_a_store_filled_in_sessions():
    from types import SimpleNamespace

    from uavbench.report.build import _commits

    def rec(commit):
        return SimpleNamespace(provenance={"git_commit": commit})

    one = "a07f602fa7d93762be965d8f6df3d741883edd63"
    assert _commits([rec(one), rec(one)]) == f"commit `{one}`"
    mixed = [rec(one), rec("dbe583d5c025d9955d5aceefa03f79d09b71d273-dirty"), rec(one)]
    assert _commits(mixed) == ("2 commits (records per commit): `a07f602` (2), `dbe583d-dirty` (1)")
    assert _commits([]) == "commit `?`"
    moved = SimpleNamespace(provenance={"git_commit": one, "git_commit_at_record": "b" * 40})
    assert _commits([rec(one), moved]) == (
        f"commit `{one}`; 1 record(s) ran while the checkout changed under their worker "
        "(`git_commit_at_record`)"
    )


def test_offline_column_shows_a_loaded_policys_training_time():
    """A learner job that loaded a cached policy reports the training it cost (the
    checkpoint's train_wall_s), not the second it took to load; solvers keep their own."""
    solver = {"wall_offline_s": 4.41}
    assert tables.offline_s(solver) == 4.41
    # records with the field: the job's own offline time plus the earlier training
    loaded = {"train_wall_s": 2498.5, "train_wall_s_earlier": 2498.5, "wall_offline_s": 2.5}
    trained = {"train_wall_s": 491.5, "train_wall_s_earlier": 0.0, "wall_offline_s": 605.75}
    resumed = {"train_wall_s": 600.0, "train_wall_s_earlier": 400.0, "wall_offline_s": 250.0}
    assert tables.offline_s(loaded) == 2501.0
    assert tables.offline_s(trained) == 605.75  # the base plan's time stays in
    assert tables.offline_s(resumed) == 650.0
    # older records: from policy_source
    for stats in (loaded, trained, resumed):
        del stats["train_wall_s_earlier"]
    loaded["policy_source"], trained["policy_source"] = "cache", "trained"
    resumed["policy_source"] = "resumed"
    assert tables.offline_s(loaded) == 2501.0
    assert tables.offline_s(trained) == 605.75
    assert tables.offline_s(resumed) == 600.0


def test_opso_finding_quotes_the_papers_numbers_the_right_way_round():
    """The paper has OPSO ahead (5.30e6 vs. GPSO 3.90e6 bit/J); the finding says OPSO
    cannot *beat* GPSO by that margin and quotes the numbers from the reference file."""
    ref = tables.paper_reference()["ee_bit_per_joule"]
    assert ref["opso"] > ref["gpso"]
    finding = tables.inconsistencies()[-1]
    assert "cannot beat GPSO" in finding
    assert f"OPSO {ref['opso']:.2e} vs. GPSO {ref['gpso']:.2e} bit/J" in finding
    assert "5.30e+06" in finding and "3.90e+06" in finding


def test_the_gap_compares_the_bound_with_covered_runs_only():
    """A run from another start (a learner's pre-placement, say) or below the power floor
    may beat the bound without contradicting it; the gap uses the best covered run."""
    from types import SimpleNamespace

    from uavbench.store import problem_key

    job = {"experiment": "main", "scenario": "tiny", "scenario_label": "tiny", "seed": 0}
    bound = {
        "kind": "reachable",
        "value": 10.0,
        "details": {"power_floor_w": 0.25, "start_m": [[0.0, 0.0]]},
    }
    refs = {problem_key(job): {"bounds": {"reachable": bound}}}

    def rec(label, ee, start, power):
        facts = {"start_m": [start], "min_tx_power_w": power}
        return SimpleNamespace(
            ok=True,
            job={**job, "label": label},
            plan_facts=facts,
            metrics={"ee": ee, "feasible": True},
        )

    records = [
        rec("covered", 9.0, [0.0, 0.0], 1.0),
        rec("elsewhere", 11.0, [5.0, 0.0], 1.0),
        rec("whisper", 10.5, [0.0, 0.0], 0.1),
    ]
    assert tables.best_certified(records, refs) == {problem_key(job): (9.0, "covered")}
    assert tables.best_known(records)[problem_key(job)] == (11.0, "elsewhere")


def test_cluster_sizes_are_listed_in_the_papers_cluster_order():
    ours = [[3200, 3000], [700, 3400], [3250, 600], [1000, 1200]]
    paper = [[3224.35, 3088.92], [3249.8, 596], [1060, 1170], [727.2, 3433.1]]
    assert tables.in_paper_order(ours, [82, 57, 196, 65], paper) == [82, 196, 65, 57]
    assert tables.in_paper_order(ours[:3], [1, 2, 3], paper) == [1, 2, 3]  # another M: as is


def test_provenance_counts_records_whose_settings_this_code_resolves_differently():
    """A store filled over sessions can hold records of a budget that changed since; the
    report says how many (run-all redoes them) and names one."""
    from types import SimpleNamespace

    from uavbench.registry import get_method
    from uavbench.report.build import _stale_note
    from uavbench.settings import as_dict

    now = as_dict(get_method("gpso").resolve_budget("quick", None))
    job = {"method": "gpso", "budget": "quick", "config": None}
    fresh = SimpleNamespace(key="main/gpso/tiny/seed0", job=job, stats={"settings": now})
    old = SimpleNamespace(
        key="main/gpso/tiny/seed1", job=job, stats={"settings": {**now, "iterations": 3}}
    )
    assert _stale_note([fresh]) == ""
    note = _stale_note([fresh, old])
    assert note.startswith(" 1 record(s) ran with settings this code resolves differently")
    assert "`main/gpso/tiny/seed1`" in note and "iterations" in note


def test_runs_of_an_earlier_tuning_are_left_out_and_counted():
    """A re-tune runs its jobs under a new hash; the old tuned runs stay in runs/ and
    would otherwise join the new ones in every table."""
    from types import SimpleNamespace

    from uavbench.registry import get_method
    from uavbench.report.build import _current_tunings
    from uavbench.settings import as_dict

    quick = as_dict(get_method("gpso").resolve_budget("quick"))
    now, before = {**quick, "w": 0.5}, {**quick, "w": 0.9}

    def rec(budget, settings):
        job = {"method": "gpso", "budget": budget, "config": None}
        return SimpleNamespace(ok=True, job=job, stats={"settings": settings})

    default, new, old = (
        rec("quick", quick),
        rec({"tuned": now}, now),
        rec({"tuned": before}, before),
    )
    kept, left_out = _current_tunings([default, new, old], [{"method": "gpso", "settings": now}])
    assert kept == [default, new] and left_out == 1
    assert _current_tunings([default, old], []) == ([default, old], 0)  # no tuned file
