"""The report: numbers equal re-scored stored plans, LaTeX is well formed, figures exist."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

import uavbench as ub
from uavbench import store
from uavbench.jobs import bound_experiments, expand_jobs, load_profile
from uavbench.report import tables
from uavbench.report.build import build_report
from uavbench.runner import run_jobs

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
    # tables.tex + ee, gap, iqm, 2 x improvement, violations, operations, paper and the
    # equal-compute targets and profile: one file per table, a wide one holding its parts
    assert len(tex_files) == 11
    assert (results / "tables" / "anytime-targets.tex").is_file()
    ee = (results / "tables" / "ee.tex").read_text()
    assert [f"tab:ee{s}" for s in ("", "-bound", "-quality")] == re.findall(r"label\{(.*?)\}", ee)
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
        importlib.import_module(m)
        for m in ("uavbench.deploy", "uavbench.methods", "uavbench.env_world")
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
    from uavbench.report.build import problem_references as refs

    return refs(root)[0]


def _two_column_class() -> str:
    """IEEEtran where it is installed (texlive-publishers), else a two-column article."""
    import shutil
    import subprocess

    if shutil.which("kpsewhich"):
        found = subprocess.run(["kpsewhich", "IEEEtran.cls"], capture_output=True, text=True)
        if found.stdout.strip():
            return "\\documentclass{IEEEtran}"
    return "\\documentclass[twocolumn]{article}"


def _pdflatex(tmp_path, body: str, name: str = "doc") -> str:
    """Compile ``body`` in a two-column page with the README's preamble; its log. Skips,
    with the reason, without pdflatex, booktabs or adjustbox."""
    import shutil
    import subprocess

    if shutil.which("pdflatex") is None:
        pytest.skip("pdflatex is not installed (apt-get install texlive-latex-extra)")
    doc = tmp_path / f"{name}.tex"
    doc.write_text(
        f"{_two_column_class()}\n{tables.LATEX_PREAMBLE}\n\\begin{{document}}\n{body}\n"
        "\\end{document}\n"
    )
    out = subprocess.run(
        ["pdflatex", "-interaction=nonstopmode", "-halt-on-error", doc.name],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    log = (tmp_path / f"{name}.log").read_text(errors="replace")
    if "File `adjustbox.sty' not found" in log or "File `booktabs.sty' not found" in log:
        pytest.skip("booktabs or adjustbox is missing (apt-get install texlive-latex-extra)")
    assert out.returncode == 0, log[-2000:]
    return log


def test_tables_compile_in_a_two_column_page_without_overfull_boxes(results, tmp_path):
    """pdflatex, booktabs and adjustbox: tables.tex inside a minimal two-column document
    (IEEEtran where installed) compiles with no error and no overfull box. Skipped, with
    the reason, without TeX."""
    log = _pdflatex(tmp_path, f"\\input{{{results / 'tables.tex'}}}")
    assert "Overfull \\hbox" not in log, [line for line in log.splitlines() if "Overfull" in line]
    assert (tmp_path / "doc.pdf").stat().st_size > 1000


def _widened(df):
    """``df`` with the longest names and cells of the quick report (its long experiment,
    method and scenario names, five-seed intervals): the widest the tables get there."""
    long = {
        "experiment": "unseen-users",
        "method": "matd3-strong",
        "scenario": "paper-accel",
        "controller": "replay",
        "EE (Mbit/J) [95% CI] (n)": "5.461 [5.434, 5.483] (n=10)",
        "EE (Mbit/J)": "5.461 [5.434, 5.483] (n=10)",
        "online (s)": "0.000127",
        "offline (s)": "2.5e+03",
    }
    df = df.copy()
    for col, value in long.items():
        if col in df.columns:
            df[col] = value
    return df


ROBUSTNESS_ROW = {
    "method": "matd3-strong",
    "controller": "replan",
    "level": "9.6e+08",
    "EE (Mbit/J)": "5.492 [5.491, 5.493] (n=3)",
    "coverage (%)": "99.98",
    "unsafe slots (%)": "76.3",
    "rate viol. (%)": "0.0135",
    "feasible": "3/3",
    "FLOP per decision": "1.55e+06",
    "delay (slots)": "1/2",
    "EE retained (%)": "99.97 (2 pairs)",
}
"""A closed-loop table row as wide as the quick report's (robustness._row's columns)."""

PAPER_ROW = {
    "quantity": "TAKM users per cluster (in the paper's cluster order)",
    "paper": "151.31 (363 from its centroid)",
    "suite": "82/196/65/57",
    "ratio": "-",
}
"""The paper table's widest deployment row (the tiny profile has no paper scenario)."""

TUNING_ROW = {
    "experiment": "unseen-users",
    "method": "matd3-strong",
    "default EE (Mbit/J)": "5.461 [5.434, 5.483] (n=5)",
    "tuned EE (Mbit/J)": "5.471 [5.454, 5.487] (n=5)",
    "change (%) [95% CI]": "0.183 [-0.12, 0.41]",
    "default feasible": "3/5",
    "tuned feasible": "5/5",
    "tuning score default": "0.9513",
    "tuning score best": "0.9876",
    "trials": "24/24",
    "tuning wall (s)": "2.5e+03",
}
"""A tuning table row (report.tuning's columns)."""


def _natural_widths(tmp_path, tex: str) -> tuple[dict[str, float], float, float, float]:
    """Every table of ``tex`` measured by pdflatex in the two-column page: (label ->
    natural width of its tabular in the table's \\small type, pt), the text width, and
    the \\small and \\footnotesize sizes of the class (pt)."""
    found = re.findall(
        r"\\centering\\small\n\\caption\{.*?\}\n\\label\{(.*?)\}\n"
        r"\\begin\{adjustbox\}\{max width=\\textwidth\}\n(.*?)\\end\{adjustbox\}",
        tex,
        re.S,
    )
    assert len(found) == tex.count("\\begin{table*}"), "every table is \\small and adjustbox'd"
    probes = [f"\\sbox0{{\\small {t}}}\\typeout{{UAVW {lab} \\the\\wd0}}" for lab, t in found]
    sizes = (
        "\\makeatletter\\typeout{UAVTEXT \\the\\textwidth}"
        "{\\small\\typeout{UAVSMALL \\f@size}}{\\footnotesize\\typeout{UAVFOOT \\f@size}}"
        "\\makeatother"
    )
    log = _pdflatex(tmp_path, "\n".join([sizes, *probes]), name="measure")
    widths = {lab: float(w) for lab, w in re.findall(r"UAVW (\S+) ([\d.]+)pt", log)}
    assert len(widths) == len(found), log[-2000:]

    def number(tag):
        return float(re.search(rf"{tag} ([\d.]+)", log).group(1))

    return widths, number("UAVTEXT"), number("UAVSMALL"), number("UAVFOOT")


def test_no_latex_table_is_scaled_below_footnote_size(results, tmp_path):
    """Each table's tabular, measured by pdflatex at its \\small size in a two-column page
    (IEEEtran where installed, else article), is shrunk by adjustbox to the text width
    at most so far that its type stays at or above \\footnotesize: the store's tables,
    those same tables with the quick report's longest names and cells, and a closed-loop
    and a tuning table as wide as the quick report's. Skipped without TeX."""
    import pandas as pd

    from uavbench.report.build import problem_references as refs

    records = store.load_records(results)
    references, labels = refs(results)
    frames = {
        "ee": _widened(tables.ee_table(records, references)),
        "gap": _widened(tables.gap_table(records, references, labels)),
        "violations": _widened(tables.violation_table(records)),
        "operations": _widened(tables.ops_table(records)),
        "paper": pd.concat([tables.paper_table(records), pd.DataFrame([PAPER_ROW])]),
        "robustness-compute": pd.DataFrame([ROBUSTNESS_ROW] * 3),
        "tuning": pd.DataFrame([TUNING_ROW] * 2),
    }
    wide = "\n".join(tables.latex_tables(name, df, "c") for name, df in frames.items())
    tex = (results / "tables.tex").read_text() + "\n" + wide.replace("{tab:", "{tab:wide-")
    widths, text_width, small, footnote = _natural_widths(tmp_path, tex)
    assert len(widths) >= 9 + 10  # the parts of the split tables are measured one by one
    for label, width in widths.items():
        size = small * min(1.0, text_width / width)
        assert size >= footnote - 1e-6, (label, f"{width:.0f} pt wide: {size:.2f} pt type")


def test_wide_latex_tables_are_split_keeping_every_column(results):
    """The 16-column EE table goes to LaTeX as EE + feasibility + rank, bound and gap,
    and coverage / violations / times, each with the key columns; every column is in a
    part; a column a split does not name gets a part of its own; other tables stay whole."""
    import pandas as pd

    from uavbench.report import latex

    ee = tables.ee_table(store.load_records(results))
    parts = latex.split_frame("ee", ee)
    assert [p[0] for p in parts] == ["", "bound", "quality"]
    keys = ["experiment", "method", "scenario"]
    assert all(list(frame.columns[:3]) == keys for _, _, frame in parts)
    assert {c for _, _, f in parts for c in f.columns} == set(ee.columns)
    assert all(len(f.columns) <= 9 for _, _, f in parts)
    tex = tables.latex_tables("ee", ee, "Energy efficiency")
    assert tex.count("\\begin{table*}") == 3
    assert "Energy efficiency (2 of 3: bound and gap)" in tex and "{tab:ee-bound}" in tex
    extra = ee.assign(new=["1"] * len(ee))
    assert latex.split_frame("ee", extra)[-1][2].columns.tolist() == [*keys, "new"]
    robust = latex.split_frame("robustness-wind", pd.DataFrame([ROBUSTNESS_ROW]))
    assert {c for _, _, f in robust for c in f.columns} == set(ROBUSTNESS_ROW)
    ops = latex.split_frame("operations", tables.ops_table(store.load_records(results)))
    assert "particle evals" in ops[1][2].columns  # the measured part takes the rest
    small = pd.DataFrame({"a": ["x"], "b": ["1"]})
    assert latex.split_frame("paper", small) == [("", "", small)]
    assert tables.latex_tables("paper", small, "c").count("\\begin{table*}") == 1


def test_latex_headers_go_on_two_lines_and_cells_are_escaped():
    from uavbench.report import latex

    assert latex.header_lines("EE (Mbit/J) [95% CI] (n)") == ["EE (Mbit/J)", "[95% CI] (n)"]
    assert latex.header_lines("unsafe slots (%)") == ["unsafe slots", "(%)"]
    assert latex.header_lines("FLOPs per decision") == ["FLOPs per", "decision"]
    assert latex.header_lines("feasible") == ["feasible"]
    head = latex._header("EE (Mbit/J) [95% CI] (n)", "r")
    assert head == "\\begin{tabular}[b]{@{}r@{}}EE (Mbit/J) \\\\ {}[95\\% CI] (n)\\end{tabular}"
    assert latex.latex_escape("a_b & 50% #1 {x} ~ $ <> m/s^2 \\") == (
        "a\\_b \\& 50\\% \\#1 \\{x\\} \\textasciitilde{} \\$ $<$$>$ m/s$^2$ \\textbackslash{}"
    )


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
    assert page.count('<table class="sortable">') == len(tex) == 10  # every table, whole
    for src in srcs:  # every figure links to its full-size file
        assert f'<a href="{src}" title="the full-size figure"><img src="{src}"' in page
    figcaptions = re.findall(r"<figcaption>(.*?)</figcaption>", page)
    assert figcaptions and not [c for c in figcaptions if "`" in c]  # Markdown rendered
    assert any("<code>" in c for c in figcaptions)
    assert (results / "index.html").stat().st_mtime <= (results / "REPORT.md").stat().st_mtime


def _browser() -> str:
    """Chromium's path; skips, with the reason, without it."""
    import shutil

    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        pytest.skip("chromium is not installed (apt-get install chromium)")
    return browser


BROWSER_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--virtual-time-budget=5000"]


def test_html_page_in_a_real_browser(results, tmp_path):
    """Headless Chromium loads the page: no console error, every figure decodes, and a
    screenshot is taken. Skipped, with the reason, without Chromium."""
    import subprocess

    browser, flags = _browser(), BROWSER_FLAGS
    url = (results / "index.html").resolve().as_uri()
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
        return store.Record(
            job={**job, "label": label},
            key=label,
            config_hash="",
            status="ok",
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

    from uavbench.registry import get_method
    from uavbench.report.build import _current_tunings
    from uavbench.settings import as_dict

    quick = as_dict(get_method("gpso").resolve_budget("quick"))
    now, before = {**quick, "w": 0.5}, {**quick, "w": 0.9}

    def rec(budget, settings):
        job = {"method": "gpso", "budget": budget, "config": None}
        return store.Record(
            job=job, key=str(budget), config_hash="", status="ok", stats={"settings": settings}
        )

    default, new, old = (
        rec("quick", quick),
        rec({"tuned": now}, now),
        rec({"tuned": before}, before),
    )
    kept, left_out = _current_tunings([default, new, old], [{"method": "gpso", "settings": now}])
    assert kept == [default, new] and left_out == 1
    assert _current_tunings([default, old], []) == ([default, old], 0)  # no tuned file


@pytest.fixture
def drawn(monkeypatch):
    """The figures the report functions draw, kept open instead of saved."""
    from uavbench.report import figures

    kept = []
    monkeypatch.setattr(figures, "save", lambda fig, path, pdf=False: kept.append(fig) or [path])
    yield kept
    import matplotlib.pyplot as plt

    for fig in kept:
        plt.close(fig)


def _point(level, ee, unsafe=0.0, feasible=True, band=0.01e6):
    return (level, ee, ee - band, ee + band, unsafe, unsafe, unsafe + 1.0, feasible)


def test_robustness_figure_shows_every_panels_data(drawn):
    """Every panel has its lines inside its axis limits; compute, one level and its calm
    point, gets a categorical axis ("calm" first, then the processors fastest first)
    instead of a log axis with the calm point dropped."""
    from uavbench.report import figures

    curves = {
        "compute": {"a": [_point(0.0, 5.5e6), _point(9.6e8, 5.4e6)]},
        "wind": {"a": [_point(0.0, 5.5e6), _point(6.0, 5.0e6, 3.0, False)]},
    }
    figures.robustness(curves, "r.png", units={"compute": "FLOP/s", "wind": "m/s"})
    axes = drawn[0].axes
    assert len(axes) == 4 and all(ax.get_xscale() == "linear" for ax in axes)
    for ax in axes:
        (line,) = ax.get_lines()
        x, y = (np.asarray(v, float) for v in line.get_data())
        lo, hi = ax.get_xlim()
        assert len(x) == 2 and np.isfinite(y).all() and (lo < x).all() and (x < hi).all()
        ylo, yhi = ax.get_ylim()
        assert ((ylo <= y) & (y <= yhi)).all()
    compute = [ax for ax in axes if ax.get_title() == "compute"][0]
    assert [t.get_text() for t in compute.get_xticklabels()] == ["calm", "9.6e+08"]
    assert "FLOP/s" in axes[2].get_xlabel()  # the bottom row is labelled with the unit
    where, ticks = figures.level_positions(
        {"a": [(0.0,), (4e8,)], "b": [(9.6e8,), (0.0,)]}, categorical=True, descending=True
    )
    assert where == {0.0: 0.0, 9.6e8: 1.0, 4e8: 2.0}
    assert [t for _, t in ticks] == ["calm", "9.6e+08", "4e+08"]
    assert figures.level_positions({"a": [(0.0,), (6.0,)]}, False, False) == (
        {0.0: 0.0, 6.0: 6.0},
        None,
    )


def test_performance_profile_bands_are_light_under_distinct_lines(drawn):
    from uavbench.report import figures

    tau = np.linspace(0.7, 1.0, 31)
    profiles = {f"m{i}": (np.full(31, 0.5), np.full(31, 0.2), np.full(31, 0.9)) for i in range(12)}
    figures.performance_profiles(profiles, tau, "p.png")
    ax = drawn[0].axes[0]
    bands, lines = ax.collections, ax.get_lines()
    assert len(bands) == len(lines) == 12
    assert all(b.get_alpha() <= 0.1 and not np.any(b.get_linewidths()) for b in bands)
    assert min(line.get_zorder() for line in lines) > max(b.get_zorder() for b in bands)
    looks = {(line.get_color(), line.get_linestyle()) for line in lines}
    assert len(looks) == 12  # colour and dash tell every method apart
    assert all(line.get_linewidth() >= 1.5 for line in lines)


def test_convergence_figure_is_in_mbit_per_joule_with_named_curves(drawn):
    from uavbench.report import figures

    curves = {
        "sca/paper/s0": {
            "ee_fixed": [5.495e6, 5.4977e6, 5.5e6],
            "surrogate_ee": [5.49e6, 5.496e6, ""],
        },
        "sca-blocks/paper/s1": {"ee_fixed": [5.4e6, 5.45e6], "predicted_gain": [2e4, 1e3]},
    }
    figures.convergence(curves, "c.png")
    fig = drawn[0]
    fig.canvas.draw()
    left = [ax for ax in fig.axes if ax.get_xlabel() == "iteration"]
    assert [ax.get_title() for ax in left] == [
        "sca on paper, seed 0",
        "sca-blocks on paper, seed 1",
    ]
    for ax in left:
        assert ax.get_ylabel() == "EE (Mbit/J)"
        ys = np.concatenate([line.get_ydata() for line in ax.get_lines()])
        assert 5.3 < np.nanmin(ys) and np.nanmax(ys) < 5.6  # Mbit/J, not bit/J
        ticks = [t for t in ax.get_xticks() if ax.get_xlim()[0] <= t <= ax.get_xlim()[1]]
        assert ticks and all(float(t).is_integer() for t in ticks)
        assert not ax.yaxis.get_offset_text().get_text()  # no "1e6" or "+5.49" offset
    twin = [ax for ax in fig.axes if ax not in left]
    assert [ax.get_ylabel() for ax in twin] == ["predicted gain (Mbit/J)"]
    names = [t.get_text() for t in fig.legends[0].get_texts()]
    assert names == [
        figures.CONVERGENCE_CURVES[k][0] for k in ("ee_fixed", "surrogate_ee", "predicted_gain")
    ]
    assert not [n for n in names if "_" in n]


def test_markdown_renders_the_subset_and_escapes_the_rest():
    from uavbench.report.html import inline_markdown, markdown_html

    assert inline_markdown("`main` on **tiny**, *one* _run_, [fig](figures/a.png)") == (
        "<code>main</code> on <strong>tiny</strong>, <em>one</em> <em>run</em>, "
        '<a href="figures/a.png">fig</a>'
    )
    assert inline_markdown("<script>x</script> & `<b>`") == (
        "&lt;script&gt;x&lt;/script&gt; &amp; <code>&lt;b&gt;</code>"
    )
    assert "<a" not in inline_markdown("[x](javascript:alert(1))")  # only safe addresses
    assert "<a" not in inline_markdown('[x](" onclick="y)')
    assert inline_markdown("rank 6* and a * cell, ee_fixed, a\\|b") == (
        "rank 6* and a * cell, ee_fixed, a|b"
    )
    assert inline_markdown("`a_b` **`c`**") == "<code>a_b</code> <strong><code>c</code></strong>"
    page = markdown_html(
        "## Findings\n\nOne paragraph\ngoes on.\n\n- first **point**\n  continued\n- second\n\n"
        "### Table\n\n| method | EE (n) |\n|---|---|\n| a \\| b | 5.3 [5.2, 5.4] (n=5) |\n\n"
        "<img src=x onerror=alert(1)>\n<!-- a mark -->\n"
    )
    assert page.split("\n")[:4] == [
        "<h2>Findings</h2>",
        "<p>One paragraph goes on.</p>",
        "<ul><li>first <strong>point</strong> continued</li><li>second</li></ul>",
        "<h3>Table</h3>",
    ]
    assert '<th>method</th><th class="num">EE (n)</th>' in page
    assert '<td>a | b</td><td class="num">5.3 [5.2, 5.4] (n=5)</td>' in page
    assert "<p>&lt;img src=x onerror=alert(1)&gt;</p>" in page and "mark" not in page


def test_html_page_puts_findings_first_and_links_every_figure(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    from uavbench.report import html

    paths = []
    for name, size in (("wide", (12, 3)), ("square", (4, 4))):
        fig = plt.figure(figsize=size)
        fig.savefig(tmp_path / f"{name}.png", dpi=50)
        plt.close(fig)
        paths.append(tmp_path / f"{name}.png")
    assert html.png_size(paths[0]) == (600, 150) and html.png_size(tmp_path / "no.png") is None
    df = pd.DataFrame({"method": ["a"], "EE (Mbit/J)": ["5.1"]})
    page = html.render(
        "T",
        "made by `report`",
        {"ee": (df, "EE")},
        paths,
        {"wide": "EE of `main`, **2** runs"},
        findings_md="## Findings\n\n- **sca** leads",
    )
    order = [page.index(s) for s in ("<h1>T</h1>", 'id="findings"', 'class="note"', "<table")]
    assert order == sorted(order)
    assert '<p class="note">made by <code>report</code></p>' in page
    assert "<li><strong>sca</strong> leads</li>" in page
    assert '<figure class="full" style="max-width: 400px"><a href="figures/wide.png"' in page
    assert '<figure><a href="figures/square.png" title="the full-size figure">' in page
    assert "<figcaption>EE of <code>main</code>, <strong>2</strong> runs</figcaption>" in page
    assert '<th>method</th><th class="num">EE (Mbit/J)</th>' in page
    assert 'id="findings"' not in html.render("T", "i", {}, [], {})


def test_wide_tables_scroll_inside_their_box_in_a_real_browser(tmp_path):
    """A 40-column table in a 1400 px wide window: the page itself does not scroll
    sideways (the table's box does). Skipped without Chromium."""
    import subprocess

    import pandas as pd

    from uavbench.report import html

    browser = _browser()
    df = pd.DataFrame({f"column {i} (unit)": ["5.461 [5.434, 5.483] (n=5)"] for i in range(40)})
    page = tmp_path / "index.html"
    page.write_text(html.render("wide", "intro", {"ee": (df, "EE")}, [], {}))
    dom = subprocess.run(
        [browser, *BROWSER_FLAGS, "--window-size=1400,1000", "--dump-dom", page.as_uri()],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert 'data-fits="yes"' in dom.stdout, dom.stdout[-500:]
