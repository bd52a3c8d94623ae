"""Export format v1 from a survey DB, the study loader, the nearest-arrow rule, and the CLIs."""
from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import pytest
from starlette.testclient import TestClient

from pipeline.errors import InputError
from pipeline.paths import ROBOT_ID
from survey.app import create_app
from survey.db import Store
from survey.export import RESPONSE_COLUMNS, export_db
from survey.study import last_frame_positions, load_study, nearest_arrow
from survey.testing import shared_build


@pytest.fixture(scope="session")
def build(tmp_path_factory) -> Path:
    base = tmp_path_factory.getbasetemp()
    return shared_build(base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base)


@pytest.fixture(scope="session")
def study(build):
    return load_study(build / "videos")


def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


# --------------------------------------------------------------------------- pure functions
def test_nearest_arrow_hand_worked():
    arrows, xs, ys = [3, 1, 2], [10.0, 0.0, 4.0], [0.0, 0.0, 3.0]
    assert nearest_arrow(arrows, xs, ys, 9.0, 1.0) == 3      # d² = 2 vs 82 vs 29
    assert nearest_arrow(arrows, xs, ys, 0.5, 0.0) == 1
    assert nearest_arrow(arrows, xs, ys, 4.0, 2.0) == 2      # d² = 1
    # equidistant from arrows 1 (0,0) and 3 (10,0): the lower index wins
    assert nearest_arrow(arrows, xs, ys, 5.0, -100.0) == 1
    assert nearest_arrow([], [], [], 1.0, 1.0) is None


def test_last_frame_positions_uses_visibility_windows():
    vj = {"n_frames": 5, "agents": [
        {"arrow": 0, "first_frame": 0, "x": [0, 1, 2, 3, 4], "y": [0, 0, 0, 0, 9]},     # visible to the end
        {"arrow": 1, "first_frame": 0, "x": [5, 5], "y": [5, 5]},                       # left at frame 1
        {"arrow": 2, "first_frame": 3, "x": [7, 8], "y": [1, 2]},                       # entered at 3
        {"arrow": 3, "first_frame": 6, "x": [1], "y": [1]},                             # not yet there
    ]}
    assert last_frame_positions(vj) == ([0, 2], [4.0, 8.0], [9.0, 2.0])


def test_click_frame_falls_back_when_all_arrows_left():
    vj = {"n_frames": 10, "agents": [
        {"arrow": 0, "first_frame": 0, "x": [0, 1, 2, 3], "y": [0, 0, 0, 0]},       # frames 0-3
        {"arrow": 1, "first_frame": 2, "x": [5, 6, 7, 8, 9], "y": [1, 1, 1, 1, 2]},  # frames 2-6
    ]}
    from survey.study import click_frame

    assert click_frame(vj) == 6
    assert last_frame_positions(vj) == ([1], [9.0], [2.0])
    vj["agents"][0]["x"] += [4] * 6
    vj["agents"][0]["y"] += [7] * 6
    assert click_frame(vj) == 9 and last_frame_positions(vj) == ([0], [4.0], [7.0])


def test_load_study_rejects_bad_key(tmp_path, build):
    import shutil

    v = tmp_path / "videos"
    shutil.copytree(build / "videos", v)
    rows = (v / "key.csv").read_text().splitlines()
    rows[2] = rows[2].replace(",HO,", ",XX,").replace(",GT,", ",XX,").replace(",VFH,", ",XX,")
    (v / "key.csv").write_text("\n".join(rows) + "\n")
    with pytest.raises(InputError) as e:
        load_study(v)
    assert "line 3" in str(e.value) and "'condition'" in str(e.value)
    (v / "key.csv").write_text("\n".join(rows[:1] + [r.replace(",XX,", ",HO,") for r in rows[1:]]) + "\n")
    first_video = rows[2].split(",")[0]
    (v / f"{first_video}.json").unlink()
    with pytest.raises(InputError, match="per-video JSON missing"):
        load_study(v)


# --------------------------------------------------------------------------- export
def take_survey(client, study, weird_choice):
    """One participant through the API; ``weird_choice(vid, lf) -> arrow or None``."""
    h = {"X-Participant-Token": client.post("/api/start", json={"consent": True}).json()["token"]}
    client.post("/api/demographics", json={"gender": "other", "age": 44, "robotics_experience": 5}, headers=h)
    client.post("/api/training_done", json={}, headers=h)
    st = client.get("/api/state", headers=h).json()
    for part in (2, 3):
        for t in st[f"part{part}"]:
            a = {"part": part, "position": t["position"], "video_id": t["video_id"]}
            if part == 2:
                lf = study.last_frame[t["video_id"]]
                arrow = weird_choice(t["video_id"], lf)
                if arrow is None:
                    a["weird"] = 0
                else:
                    k = lf.arrows.index(arrow)
                    a.update(weird=1, weird_agent=arrow, click_x=lf.x[k], click_y=lf.y[k])
            else:
                a.update(judged_human=t["position"] % 2, naturalness=1 + t["position"] % 5)
            assert client.post("/api/trial_start", json={k: a[k] for k in ("part", "position", "video_id")},
                               headers=h).status_code == 200
            assert client.post("/api/answer", json=a, headers=h).status_code == 200
    return h


def test_export_format_v1_validates(build, study, tmp_path):
    from analysis.schema import validate_export

    store = Store(tmp_path / "e.sqlite", study, seed=5)
    with TestClient(create_app(study, store, build / "survey")) as client:
        robot_of = {}
        with open(build / "videos" / "arrows.csv", newline="") as f:
            for r in csv.DictReader(f):
                if int(r["agent_id"]) == ROBOT_ID:
                    robot_of[r["video_id"]] = int(r["arrow"])
        # participant 1 always points at the robot when there is one, else at the first arrow
        take_survey(client, study, lambda vid, lf: robot_of.get(vid, lf.arrows[0]))
        # participant 2 never notices anything; participant 3 always points at a non-robot arrow
        take_survey(client, study, lambda vid, lf: None)
        take_survey(client, study, lambda vid, lf: next(a for a in lf.arrows if a != robot_of.get(vid)))
        # participant 4 stops after demographics + 1 trial; participant 5 never gives demographics
        h = {"X-Participant-Token": client.post("/api/start", json={"consent": True}).json()["token"]}
        client.post("/api/demographics", json={"gender": "male", "age": 20, "robotics_experience": 1}, headers=h)
        client.post("/api/training_done", json={}, headers=h)
        t = client.get("/api/state", headers=h).json()["part2"][0]
        client.post("/api/trial_start", json={"part": 2, "position": 1, "video_id": t["video_id"]}, headers=h)
        client.post("/api/answer", json={"part": 2, "position": 1, "video_id": t["video_id"], "weird": 0}, headers=h)
        client.post("/api/start", json={"consent": True})
    store.close()
    out = tmp_path / "export"
    skipped = export_db(tmp_path / "e.sqlite", out)
    assert skipped == 1
    problems = validate_export(out / "participants.csv", out / "responses.csv", build / "videos" / "key.csv")
    assert problems == [], [str(p) for p in problems]

    parts = read_csv(out / "participants.csv")
    assert [(p["participant_id"], p["completed"]) for p in parts] == [
        ("P00001", "true"), ("P00002", "true"), ("P00003", "true"), ("P00004", "false")]
    resp = read_csv(out / "responses.csv")
    assert list(resp[0].keys()) == list(RESPONSE_COLUMNS)
    n = len(study.part2) + len(study.part3)
    assert len(resp) == 3 * n + 1
    cond = study.condition
    for r in resp:
        assert r["condition"] == cond[r["video_id"]]
        if r["part"] == "3":
            assert r["weird"] == r["weird_agent"] == r["weird_agent_is_robot"] == ""
            assert r["judged_human"] == str(int(r["position"]) % 2)
            continue
        assert r["judged_human"] == r["naturalness"] == ""
        if r["participant_id"] == "P00001":
            assert r["weird"] == "1"
            expected = "" if cond[r["video_id"]] == "HO" else "1"
            assert r["weird_agent_is_robot"] == expected
        elif r["participant_id"] == "P00003":
            assert r["weird_agent_is_robot"] == ("" if cond[r["video_id"]] == "HO" else "0")
            assert r["weird_agent"] != ""
        else:
            assert r["weird"] == "0" and r["weird_agent"] == "" and r["weird_agent_is_robot"] == ""
    # positions are the order shown: 1..n per part
    p1 = [int(r["position"]) for r in resp if r["participant_id"] == "P00001" and r["part"] == "2"]
    assert p1 == list(range(1, len(study.part2) + 1))
    # the same DB exported twice gives the same bytes
    out2 = tmp_path / "export2"
    export_db(tmp_path / "e.sqlite", out2)
    for name in ("participants.csv", "responses.csv"):
        assert (out / name).read_bytes() == (out2 / name).read_bytes()


def test_db_refuses_a_different_key(build, study, tmp_path):
    Store(tmp_path / "k.sqlite", study, seed=5).close()
    other = load_study(build / "videos")
    other.part2 = other.part2[:-1]
    from survey.study import _fingerprint

    other.fingerprint = _fingerprint(other)
    with pytest.raises(InputError, match="different video key"):
        Store(tmp_path / "k.sqlite", other, seed=5)
    with pytest.raises(InputError, match="--seed 5"):
        Store(tmp_path / "k.sqlite", study, seed=6)


def test_cli_errors_and_help(tmp_path):
    py = [sys.executable, "-m", "survey"]
    r = subprocess.run(py + ["export", "--db", str(tmp_path / "missing.sqlite"), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.strip().startswith("error: ") and "missing.sqlite" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not (tmp_path / "o").exists()
    r = subprocess.run(py + ["serve", "--db", str(tmp_path / "d.sqlite"), "--build", str(tmp_path)],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "key.csv" in r.stderr
    r = subprocess.run(py + ["build", "--build", str(tmp_path / "b")], capture_output=True, text=True)
    assert r.returncode == 2 and "key.csv" in r.stderr and not (tmp_path / "b" / "survey").exists()
    for cmd in ("build", "serve", "export"):
        assert subprocess.run(py + [cmd, "--help"], capture_output=True).returncode == 0
    assert subprocess.run(py + ["nope"], capture_output=True).returncode == 2
