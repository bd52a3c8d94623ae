"""The survey statistics of the paper (Results, "Survey questionnaire"), on a loaded export.

Questions (one observation per participant × video trial):

* ``WM`` weirdness of motion — part 2 ``weird`` (0/1) by condition HO/GT/VFH;
* ``HLCA`` human-likeness of the circled arrow — part 3 ``judged_human`` (0/1);
* ``NCA`` naturalness of the circled arrow — part 3 ``naturalness`` (1–5);
* ``ID`` identification of the weird arrow as the robot — part 2 ``weird AND
  weird_agent_is_robot``, GT vs VFH only (HO discarded, as in the paper).

WM/HLCA/NCA: Kruskal–Wallis, then Dunn/Bonferroni (or pairwise Mann–Whitney/Bonferroni);
ID: Mann–Whitney U (asymptotic, continuity-corrected: the 0/1 data are all ties).  Levene
(mean-centred) and Brown–Forsythe (median-centred) for every question.  Every test runs on the
full sample and on ``n_boot`` subsamples of ``boot_size`` participants drawn without
replacement; per test the p distribution is summarised (median, max, counts below 0.05 / 0.01).

Pure computation on arrays; :func:`analyse` takes an :class:`analysis.schema.Export` and returns
a JSON-ready dict.  Figures and HTML live in :mod:`analysis.report`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from tqdm import tqdm

from analysis import stats
from analysis.power import kruskal_wallis_sample_size
from analysis.schema import ROBOT_CONDITIONS
from pipeline.paths import CONDITIONS

LIKERT = (1, 2, 3, 4, 5)
#: Paper: bootstrap subsample size (= the a-priori sample size) and number of iterations.
BOOT_SIZE = 152
N_BOOT = 100
P_THRESHOLDS = (0.05, 0.01)

QUESTIONS = {
    "WM": {"label": "weirdness of motion (part 2: weird 0/1)", "part": 2, "column": "weird",
           "conditions": CONDITIONS},
    "HLCA": {"label": "human-likeness of the circled arrow (part 3: judged_human 0/1)",
             "part": 3, "column": "judged_human", "conditions": CONDITIONS},
    "NCA": {"label": "naturalness of the circled arrow (part 3: Likert 1-5)", "part": 3,
            "column": "naturalness", "conditions": CONDITIONS},
    "ID": {"label": "weird arrow identified as the robot (part 2: weird AND weird_agent_is_robot)",
           "part": 2, "column": "weird_robot", "conditions": ROBOT_CONDITIONS},
}

#: Numbers the paper reports, for side-by-side display only (never used in computation).
PAPER = {
    "n_participants": 691,
    "gender_pct": {"male": 58.0, "female": 42.0},
    "age": {"mean": 29.44, "sd": 11.30},
    "robotics_experience": {"mean": 1.5, "sd": 0.86},
    "a_priori_n": 152,
    "weird_pct": {"HO": 37.0, "GT": 33.0, "VFH": 61.0},
    "weird_robot_pct": {"GT": 16.0, "VFH": 47.0},
    "judged_human_pct": {"HO": 80.31, "GT": 64.59, "VFH": 41.11},
    "naturalness_mean": {"HO": 4.0, "GT": 3.5, "VFH": 2.6},
    "tests": {
        "WM": {"kruskal_wallis": "p < 1e-17 in all iterations",
               "HO-VFH": "p < 1e-10 in all iterations", "GT-VFH": "p < 1e-14 in all iterations",
               "HO-GT": "p > 0.05 in 88/100 iterations, the rest p > 0.01"},
        "ID": {"mann_whitney": "p < 1e-20 over the whole bootstrap"},
        "HLCA": {"kruskal_wallis": "p < 1e-22 (bootstrap)", "GT-VFH": "p < 1e-5",
                 "HO-VFH": "p < 1e-30", "HO-GT": "p < 1e-4"},
        "NCA": {},
    },
}


# --------------------------------------------------------------------------- data layout
@dataclass
class Panel:
    """Responses as flat per-question arrays, for fast resampling by participant.

    ``values[q]``, ``cond[q]`` (index into :data:`CONDITIONS`) and ``row[q]`` (index into
    ``participant_ids``) are parallel 1-D arrays, one entry per trial.
    """

    participant_ids: np.ndarray
    values: dict
    cond: dict
    row: dict


def build_panel(responses: pd.DataFrame, participant_ids) -> Panel:
    """Arrange long-format responses (export v1 columns) into :class:`Panel` arrays.

    Parameters
    ----------
    responses : pandas.DataFrame
        Export v1 response columns, numeric answers as float (NaN where a cell is empty).
    participant_ids : sequence of str
        The participants to keep, in the order that defines ``Panel.row``.

    Returns
    -------
    Panel

    Raises
    ------
    ValueError
        A kept trial lacks the answer its question needs.
    """
    pids = np.asarray(list(participant_ids))
    r = responses.copy()
    r["weird_robot"] = ((r["weird"] == 1) & (r["weird_agent_is_robot"] == 1)).astype(float)
    r.loc[r["part"] != 2, "weird_robot"] = np.nan
    order = {p: i for i, p in enumerate(pids)}
    r = r[r["participant_id"].isin(order)]
    r = r.assign(_row=r["participant_id"].map(order)).sort_values(["_row", "part", "position"])
    values, cond, row = {}, {}, {}
    for q, spec in QUESTIONS.items():
        sub = r[(r["part"] == spec["part"]) & r["condition"].isin(spec["conditions"])]
        vals = sub[spec["column"]].to_numpy(dtype=float)
        if np.isnan(vals).any():
            raise ValueError(f"question {q}: missing answers")
        values[q] = vals
        cond[q] = sub["condition"].map({c: i for i, c in enumerate(CONDITIONS)}).to_numpy()
        row[q] = sub["_row"].to_numpy()
    return Panel(participant_ids=pids, values=values, cond=cond, row=row)


def _groups(panel: Panel, q: str, rows=None) -> dict:
    v, c = panel.values[q], panel.cond[q]
    if rows is not None:
        keep = np.zeros(len(panel.participant_ids), bool)
        keep[rows] = True
        sel = keep[panel.row[q]]
        v, c = v[sel], c[sel]
    return {name: v[c == CONDITIONS.index(name)] for name in QUESTIONS[q]["conditions"]}


# --------------------------------------------------------------------------- tests on one sample
def run_tests(groups_by_q: dict, *, posthoc: str = "dunn") -> dict:
    """All tests on one sample.

    Parameters
    ----------
    groups_by_q : dict
        ``{question: {condition: values}}`` as built by ``_groups``.
    posthoc : {"dunn", "mann_whitney"}
        Post-hoc after Kruskal–Wallis (both Bonferroni-adjusted).

    Returns
    -------
    dict
        ``{question: {test_name: result object}}`` with ``levene_mean``, ``brown_forsythe``
        and either ``mann_whitney`` (question ID) or ``kruskal_wallis`` + ``posthoc``.
    """
    out = {}
    for q, g in groups_by_q.items():
        arrs = list(g.values())
        res = {"levene_mean": stats.levene(*arrs, center="mean"),
               "brown_forsythe": stats.levene(*arrs, center="median")}
        if q == "ID":
            res["mann_whitney"] = stats.mann_whitney(g["GT"], g["VFH"], alternative="two-sided",
                                                     method="asymptotic", continuity=True)
        else:
            res["kruskal_wallis"] = stats.kruskal_wallis(*arrs)
            if posthoc == "dunn":
                res["posthoc"] = stats.dunn(g, adjust="bonferroni")
            elif posthoc == "mann_whitney":
                res["posthoc"] = stats.pairwise_mann_whitney(g, adjust="bonferroni",
                                                             method="asymptotic", continuity=True)
            else:
                raise ValueError("posthoc must be 'dunn' or 'mann_whitney'")
        out[q] = res
    return out


def _method(name: str, r) -> str:
    if name == "kruskal_wallis":
        return r.method
    if name == "posthoc":
        return r.method
    if name == "mann_whitney":
        return r.description
    return r.method


def _full_entry(name: str, r) -> dict:
    if name == "posthoc":
        return {"pairs": r.as_dict()}
    d = {"statistic": float(r.statistic), "pvalue": float(r.pvalue)}
    if hasattr(r, "df"):
        d["df"] = list(r.df) if isinstance(r.df, tuple) else r.df
    return d


def summarise_p(p: np.ndarray) -> dict:
    """Median, max and counts below 0.05 / 0.01 of bootstrap p-values."""
    p = np.asarray(p, float)
    out = {"n_iterations": int(p.size), "median": float(np.median(p)), "max": float(np.max(p)),
           "min": float(np.min(p))}
    for t in P_THRESHOLDS:
        out[f"n_below_{t}"] = int(np.sum(p < t))
    return out


# --------------------------------------------------------------------------- descriptives
def rates(panel: Panel, rows=None) -> dict:
    """Percentages and means the paper quotes (+ naturalness % per Likert level).

    Parameters
    ----------
    panel : Panel
    rows : array of int, optional
        Indices of the participants to use (a bootstrap draw); default all.

    Returns
    -------
    dict
        ``weird_pct``, ``weird_robot_pct``, ``judged_human_pct`` (percent of trials per
        condition), ``naturalness_mean`` and ``naturalness_level_pct`` (per Likert level).
    """
    g = {q: _groups(panel, q, rows) for q in QUESTIONS}
    return {
        "weird_pct": {c: 100 * float(np.mean(v)) for c, v in g["WM"].items()},
        "weird_robot_pct": {c: 100 * float(np.mean(v)) for c, v in g["ID"].items()},
        "judged_human_pct": {c: 100 * float(np.mean(v)) for c, v in g["HLCA"].items()},
        "naturalness_mean": {c: float(np.mean(v)) for c, v in g["NCA"].items()},
        "naturalness_level_pct": {c: {str(k): 100 * float(np.mean(v == k)) for k in LIKERT}
                                  for c, v in g["NCA"].items()},
    }


def demographics(participants: pd.DataFrame) -> dict:
    """Table 1: n, gender %, age mean ± sd, robotics experience mean ± sd (sd with ddof=1)."""
    n = len(participants)
    g = participants["gender"].value_counts()
    return {
        "n": int(n),
        "gender_pct": {k: 100 * float(g.get(k, 0)) / n if n else 0.0
                       for k in ("male", "female", "other", "prefer_not_to_say")},
        "age": {"mean": float(participants["age"].mean()), "sd": float(participants["age"].std())},
        "robotics_experience": {"mean": float(participants["robotics_experience"].mean()),
                                "sd": float(participants["robotics_experience"].std())},
    }


def _mean_sd(dicts: list[dict]) -> dict:
    """Element-wise bootstrap mean and sd of a list of nested dicts of floats."""
    first = dicts[0]
    if isinstance(first, dict):
        return {k: _mean_sd([d[k] for d in dicts]) for k in first}
    a = np.asarray(dicts, float)
    return {"mean": float(a.mean()), "sd": float(a.std(ddof=1)) if a.size > 1 else 0.0}


def _intervals(panel: Panel, rows=None, *, alpha=0.05, ctype="bonferroni") -> dict:
    out = {}
    for q in ("WM", "HLCA", "NCA"):
        ci = stats.comparison_intervals(_groups(panel, q, rows), alpha=alpha, ctype=ctype)
        out[q] = {c: {"mean_rank": float(m), "halfwidth": float(h)}
                  for c, m, h in zip(ci.labels, ci.center, ci.halfwidth)}
    return out


# --------------------------------------------------------------------------- the analysis
def analyse(export, *, seed: int, n_boot: int = N_BOOT, boot_size: int = BOOT_SIZE,
            posthoc: str = "dunn", progress: bool = True) -> dict:
    """Full analysis of a loaded export; returns the JSON-ready ``stats`` dict.

    Parameters
    ----------
    export : analysis.schema.Export
    seed : int
        Seeds the bootstrap (``numpy.random.default_rng(seed)``).
    n_boot, boot_size : int
        Bootstrap iterations and participants per iteration (without replacement; capped at
        the number of participants).
    posthoc : {"dunn", "mann_whitney"}
        Post-hoc after Kruskal–Wallis, both Bonferroni-adjusted.
    """
    if n_boot < 0 or boot_size < 2:
        raise ValueError(f"need n_boot >= 0 and boot_size >= 2 (got {n_boot}, {boot_size})")
    parts = export.participants
    panel = build_panel(export.responses, parts["participant_id"])
    n = len(panel.participant_ids)
    if n < 2:
        raise ValueError("need at least two participants to analyse")
    full = run_tests({q: _groups(panel, q) for q in QUESTIONS}, posthoc=posthoc)

    rng = np.random.default_rng(seed)
    size = min(boot_size, n)
    boot_p: dict = {}
    boot_rates, boot_ci = [], []
    for _ in tqdm(range(n_boot), desc="bootstrap", disable=not progress, leave=False):
        rows = np.sort(rng.choice(n, size=size, replace=False))
        res = run_tests({q: _groups(panel, q, rows) for q in QUESTIONS}, posthoc=posthoc)
        for q, tests in res.items():
            for name, r in tests.items():
                if name == "posthoc":
                    for (a, b), p in zip(r.pairs, r.pvalue):
                        boot_p.setdefault((q, name, f"{a}-{b}"), []).append(p)
                else:
                    boot_p.setdefault((q, name, None), []).append(r.pvalue)
        boot_rates.append(rates(panel, rows))
        boot_ci.append(_intervals(panel, rows))

    tests_out = {}
    for q, tests in full.items():
        tq = {"question": QUESTIONS[q]["label"], "conditions": list(QUESTIONS[q]["conditions"]),
              "n_observations": {c: int(v.size) for c, v in _groups(panel, q).items()}}
        for name, r in tests.items():
            entry = {"method": _method(name, r), "full_sample": _full_entry(name, r)}
            if name == "posthoc":
                entry["options"] = r.options
                if n_boot:
                    entry["bootstrap"] = {pair: summarise_p(boot_p[(q, name, pair)])
                                          for pair in r.as_dict()}
            else:
                if name == "mann_whitney":
                    entry["options"] = {"alternative": r.alternative, "method": r.method,
                                        "continuity": r.continuity, "ties": r.ties}
                elif name in ("levene_mean", "brown_forsythe"):
                    entry["options"] = {"center": r.center}
                if n_boot:
                    entry["bootstrap"] = summarise_p(boot_p[(q, name, None)])
            tq[name] = entry
        tests_out[q] = tq

    excluded = {k: len(v) for k, v in export.excluded.items()}
    return {
        "format": "turingwalk-survey-stats/1",
        "synthetic": export.synthetic,
        "seed": seed,
        "sample": {"n_in_export": export.n_total, "n_analysed": n, "excluded": excluded,
                   "excluded_ids": {k: list(v) for k, v in export.excluded.items()}},
        "bootstrap": {"iterations": n_boot, "participants_per_iteration": size,
                      "replacement": False, "rng": "numpy.random.default_rng(seed)"},
        "demographics": demographics(parts),
        "rates": {"full_sample": rates(panel),
                  "bootstrap": _mean_sd(boot_rates) if n_boot else None},
        "mean_ranks": {"method": ("Kruskal-Wallis mean ranks with comparison intervals "
                                  "(Hochberg & Tamhane; MATLAB multcompare style), Bonferroni "
                                  "critical value z_{1-alpha/(2m)}, alpha = 0.05"),
                       "full_sample": _intervals(panel),
                       "bootstrap": _mean_sd(boot_ci) if n_boot else None},
        "tests": tests_out,
        "power": kruskal_wallis_sample_size(),
        "paper": PAPER,
    }
