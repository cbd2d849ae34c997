"""The prediction check (uavbench/report/prediction.py): Kendall's tau against the seed-0
paper-budget table, by hand."""

from __future__ import annotations

from uavbench import store
from uavbench.report import prediction


def _rec(label, ee, feasible=True, budget="paper", scenario="paper", experiment="main"):
    job = {
        "experiment": experiment,
        "label": label,
        "method": label,
        "budget": budget,
        "scenario": scenario,
        "scenario_label": scenario,
        "seed": 0,
        "user_seed": None,
        "overrides": None,
        "n_uavs": None,
    }
    return store.Record(
        job=job,
        key=f"{label}-{scenario}-{budget}",
        config_hash="",
        status="ok",
        metrics={"ee": ee, "feasible": feasible},
    )


def test_kendall_tau_by_hand():
    """Here sca > nlp > gpso > loiter; seed 0 has nlp > gpso > sca > loiter: of the six
    pairs, (sca, nlp) and (sca, gpso) disagree, so tau = (4 - 2) / 6."""
    recs = [_rec("sca", 5.5e6), _rec("nlp", 5.4e6), _rec("gpso", 5.3e6), _rec("loiter", 5.0e6)]
    recs.append(_rec("gpso", 9e6, budget="quick"))  # not a paper-budget run: ignored
    recs.append(_rec("matd3-strong", 9e6))  # not in the seed-0 table: not ranked
    (row,) = prediction.tau_table(recs).to_dict("records")
    assert row["scenario"] == "paper" and row["methods"] == 4
    assert row["Kendall tau"] == "0.33"
    assert row["this store (best first)"] == "sca, nlp, gpso, loiter"
    assert row["seed-0 paper table"] == "nlp, gpso, sca, loiter"
    lines = prediction.prediction_lines(recs)
    assert lines[0] == "## Prediction check" and "`f32315d`" in lines[2]


def test_an_infeasible_run_ranks_last_and_too_few_methods_give_no_tau():
    """On paper-accel seed 0 gpso was infeasible (scored 0), so it ranks below loiter."""
    recs = [_rec(m, 5.0e6, scenario="paper-accel") for m in ("gpso", "loiter", "sca")]
    (row,) = prediction.tau_table(recs).to_dict("records")
    assert row["seed-0 paper table"].endswith("gpso")
    assert not len(prediction.tau_table(recs[:2]))
    assert prediction.prediction_lines([_rec("sca", 5e6, budget="quick")]) == []
