"""Export a survey database to the statistics stage's export format v1.

``participants.csv``: participant_id, gender, age, robotics_experience, completed.
``responses.csv``: participant_id, part, position, video_id, condition, weird, weird_agent,
weird_agent_is_robot, judged_human, naturalness — one row per answered trial; cells that do
not apply are empty.  ``weird_agent_is_robot`` comes from the study snapshot in the DB (the
render stage's arrows.csv: is the arrow pointed at the robot?) and is filled only when
weird = 1 in GT/VFH.  Participants who never gave demographics have no trials and are left
out (counted on stderr).  Blur/focus and other events go to ``events.csv`` beside them.
"""
from __future__ import annotations

import argparse
import csv
import io
import sys
from pathlib import Path

from pipeline.atomic import atomic_path
from pipeline.errors import run_cli

from .db import open_readonly
from .study import Study

PARTICIPANT_COLUMNS = ("participant_id", "gender", "age", "robotics_experience", "completed")
RESPONSE_COLUMNS = ("participant_id", "part", "position", "video_id", "condition", "weird", "weird_agent",
                    "weird_agent_is_robot", "judged_human", "naturalness")
EVENT_COLUMNS = ("participant_id", "type", "part", "position", "t_ms", "server_time")


def _cell(v) -> str:
    return "" if v is None else str(v)


def response_row(study: Study, pid: str, r) -> list[str]:
    """One responses.csv row from an answers row (pure apart from the study lookup)."""
    cond = study.condition[r["video_id"]]
    is_robot = None
    if r["part"] == 2 and r["weird"] == 1 and cond in ("GT", "VFH"):
        is_robot = int(study.is_robot(r["video_id"], r["weird_agent"]))
    weird_agent = r["weird_agent"] if r["part"] == 2 and r["weird"] == 1 else None
    return [pid, str(r["part"]), str(r["position"]), r["video_id"], cond,
            _cell(r["weird"] if r["part"] == 2 else None), _cell(weird_agent), _cell(is_robot),
            _cell(r["judged_human"] if r["part"] == 3 else None), _cell(r["naturalness"] if r["part"] == 3 else None)]


def export_tables(con, study: Study) -> tuple[str, str, str, int]:
    """CSV texts (participants, responses, events) and the number of participants left out."""
    p_out, r_out, e_out = io.StringIO(), io.StringIO(), io.StringIO()
    pw, rw, ew = (csv.writer(x, lineterminator="\n") for x in (p_out, r_out, e_out))
    pw.writerow(PARTICIPANT_COLUMNS)
    rw.writerow(RESPONSE_COLUMNS)
    ew.writerow(EVENT_COLUMNS)
    skipped = 0
    pids = {}
    for p in con.execute("SELECT * FROM participants ORDER BY seq"):
        if p["demographics_at"] is None:
            skipped += 1
            continue
        pids[p["seq"]] = p["participant_id"]
        pw.writerow([p["participant_id"], p["gender"], p["age"], p["robotics_experience"],
                     "true" if p["completed_at"] is not None else "false"])
    for r in con.execute("SELECT * FROM answers ORDER BY seq, part, position"):
        if r["seq"] in pids:
            rw.writerow(response_row(study, pids[r["seq"]], r))
    for e in con.execute("SELECT * FROM events ORDER BY id"):
        if e["seq"] in pids:
            ew.writerow([pids[e["seq"]], e["type"], _cell(e["part"]), _cell(e["position"]), _cell(e["t_ms"]),
                         f"{e['at']:.3f}"])
    return p_out.getvalue(), r_out.getvalue(), e_out.getvalue(), skipped


def export_db(db: str | Path, out: str | Path) -> int:
    """Write participants.csv, responses.csv and events.csv into ``out`` (atomically)."""
    con, study, _ = open_readonly(db)
    try:
        ptxt, rtxt, etxt, skipped = export_tables(con, study)
    finally:
        con.close()
    out = Path(out)
    # texts are complete in memory before any file is touched; each file is replaced atomically
    for name, text in (("participants.csv", ptxt), ("responses.csv", rtxt), ("events.csv", etxt)):
        with atomic_path(out / name) as tmp:
            tmp.write_text(text, encoding="utf-8")
    return skipped


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m survey export", description=__doc__.splitlines()[0])
    ap.add_argument("--db", required=True, help="survey SQLite database written by `survey serve`")
    ap.add_argument("--out", required=True, help="output folder for participants.csv, responses.csv, events.csv")
    args = ap.parse_args(argv)
    skipped = export_db(args.db, args.out)
    print(f"exported to {args.out} ({skipped} participant(s) without demographics left out)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(run_cli(main))
