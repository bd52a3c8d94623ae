"""Metric statistics against scipy, and ``python -m pipeline metrics`` end to end on two
zara01 experiments × HO/GT/VFH."""
from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from scipy import stats as st

from pipeline import metrics_report as R
from pipeline import simulate
from pipeline.errors import run_cli

GROUPS = {  # seven values per condition, with a tie across groups
    "HO": [0.91, 0.95, 0.97, 0.93, 0.99, 0.96, 0.94],
    "GT": [0.90, 0.96, 0.92, 0.97, 0.93, 0.95, 0.94],
    "VFH": [0.70, 0.95, 0.81, 0.99, 0.62, 0.88, 0.77],
}


def test_metric_stats_match_scipy_conventions():
    df = pd.DataFrame([{"condition": c, "experiment": f"e{i}", "pr": v}
                       for c, vals in GROUPS.items() for i, v in enumerate(vals)])
    out = R.metric_stats(df, "pr")
    g = list(GROUPS.values())
    kw = st.kruskal(*g)
    assert out["kruskal_wallis"]["statistic"] == pytest.approx(kw.statistic)
    assert out["kruskal_wallis"]["pvalue"] == pytest.approx(kw.pvalue)
    lv = st.levene(*g, center="mean")
    assert out["levene"]["statistic"] == pytest.approx(lv.statistic)
    assert out["levene"]["pvalue"] == pytest.approx(lv.pvalue)
    assert out["levene"]["df"] == [2, 18] and out["levene"]["options"]["center"] == "mean"
    bf = st.levene(*g, center="median")
    assert out["brown_forsythe"]["statistic"] == pytest.approx(bf.statistic)
    pair = out["levene_posthoc"]["pairs"]["HO-VFH"]
    raw = st.levene(GROUPS["HO"], GROUPS["VFH"], center="mean").pvalue
    assert pair["pvalue_raw"] == pytest.approx(raw) and pair["pvalue"] == pytest.approx(min(1, 3 * raw))
    assert out["levene_posthoc"]["options"] == {"center": "mean", "adjust": "bonferroni",
                                                "n_comparisons": 3}
    assert out["descriptive"]["VFH"]["sd"] == pytest.approx(np.std(GROUPS["VFH"], ddof=1))
    assert R.ranking(out) == ["HO", "GT", "VFH"]


EXPS = [{"id": "m1", "scene": "zara01", "start_s": 180.16, "duration_s": 15.0, "target": 71},
        {"id": "m2", "scene": "zara01", "start_s": 319.28, "duration_s": 15.0, "target": 137}]


@pytest.fixture()
def small_study(study_build):
    return study_build(EXPS)


def test_metrics_cli_end_to_end(small_study, capsys):
    b, cfg = small_study
    # a missing run is a clear input error and writes nothing
    assert run_cli(R.main, ["--build", str(b), "--config", str(cfg)]) == 2
    assert "runs/HO/m1/run.json: missing run output" in capsys.readouterr().err
    assert not (b / "metrics.csv").exists()
    for c in ("HO", "GT", "VFH"):
        for e in EXPS:
            assert run_cli(simulate.main, ["--run", f"{c}/{e['id']}", "--build", str(b),
                                           "--config", str(cfg), "--no-recording"]) == 0
    assert run_cli(R.main, ["--build", str(b), "--config", str(cfg)]) == 0
    df = pd.read_csv(b / "metrics.csv")
    assert list(df.columns[:6]) == ["condition", "experiment", "plr", "pr", "cpd", "success"]
    assert list(zip(df.condition, df.experiment)) == [(c, e["id"]) for c in ("HO", "GT", "VFH")
                                                      for e in EXPS]
    assert df.success.eq(1).all()
    assert df.plr.between(0, 1).all() and df.pr.between(0, 1).all() and df.cpd.between(0, 1).all()
    # recompute HO m2's PLR independently from the file: path until 0.3 m from its last point
    tr = pd.read_csv(b / "runs/HO/m2/trajectories.csv")
    p = tr[tr.is_target == 1].sort_values("frame")[["x_m", "y_m"]].to_numpy()
    g = p[-1]
    k = np.flatnonzero(np.hypot(*(p - g).T) <= 0.3)[0]
    seg = p[:k + 1]
    plr = np.hypot(*(seg[-1] - seg[0])) / np.hypot(*np.diff(seg, axis=0).T).sum()
    assert df.loc[(df.condition == "HO") & (df.experiment == "m2"), "plr"].item() == \
        pytest.approx(plr, rel=1e-5)
    stats = json.loads((b / "metrics_stats.json").read_text())
    for m in ("plr", "pr", "cpd"):
        e = stats["metrics"][m]
        assert e["kruskal_wallis"]["test"].startswith("Kruskal-Wallis")
        assert e["levene"]["options"]["center"] == "mean"
        assert e["brown_forsythe"]["options"]["center"] == "median"
        assert e["levene"]["df"] == [2, 3]  # 3 groups x 2 experiments here
        vals = [df.loc[df.condition == c, m].to_numpy() for c in ("HO", "GT", "VFH")]
        assert e["kruskal_wallis"]["pvalue"] == pytest.approx(st.kruskal(*vals).pvalue)
    md = (b / "metrics_report.md").read_text()
    assert "0.286" in md and "3.75" in md and "HO > GT > VFH" in md
    assert f"{stats['metrics']['pr']['kruskal_wallis']['pvalue']:.3f}" in md
    assert (b / "metrics_fig2.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
