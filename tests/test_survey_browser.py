"""A participant takes the whole survey in Debian's Chromium (Playwright), videos really playing.

Needs /usr/bin/chromium (CI installs it: ``apt-get install -y chromium``); the test fails,
rather than skips, when it is missing.  Uses the shared fabricated study (1 s clips, 6 videos
per part).  Playwright's string predicates use eval, which the site's CSP forbids, so the test
polls with function-evaluations instead (those run outside the page's CSP).
"""
from __future__ import annotations

import csv
import os
import sqlite3
import time
from pathlib import Path

import httpx
import pytest

from pipeline.paths import ROBOT_ID
from survey.app import create_app
from survey.db import Store
from survey.export import export_db
from survey.live import running_server
from survey.study import load_study
from survey.testing import shared_build

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--autoplay-policy=no-user-gesture-required", "--headless", "--no-sandbox", "--disable-gpu",
        "--disable-quic", "--no-first-run", "--disable-background-networking", "--disable-component-update",
        "--disable-sync"]


@pytest.fixture(scope="session")
def build(tmp_path_factory) -> Path:
    base = tmp_path_factory.getbasetemp()
    return shared_build(base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base)


def wait_js(page, expr: str, timeout: float = 20.0):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if page.evaluate("() => !!(" + expr + ")"):
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {expr}")


VIDEO = "document.getElementById('jspsych-video-button-response-stimulus')"
ENDED = "document.getElementById('survey').dataset.videoEnded === '1'"


def state(url, page):
    token = page.evaluate("() => localStorage.getItem('turingwalk_token')")
    return httpx.get(url + "/api/state", headers={"X-Participant-Token": token}).json()


def next_trial(url, page, part):
    return next(t for t in state(url, page)[f"part{part}"] if not t["answered"])


def watch_to_end(page):
    """The video autoplays without controls; the answer buttons unlock only at its end."""
    wait_js(page, VIDEO + " && " + VIDEO + ".currentTime > 0")
    assert page.evaluate("() => " + VIDEO + ".controls") is False
    assert page.evaluate("() => Array.from(document.querySelectorAll('#jspsych-video-button-response-btngroup "
                         "button')).every(b => b.disabled)"), "answers must wait for the end of the video"
    wait_js(page, ENDED)
    assert page.evaluate("() => " + VIDEO + ".ended") is True


def click_video_px(page, x, y):
    box = page.locator("#tw-frameclick-canvas").bounding_box()
    w, h = page.evaluate("() => [document.getElementById('tw-frameclick-canvas').width,"
                         " document.getElementById('tw-frameclick-canvas').height]")
    page.mouse.click(box["x"] + x * box["width"] / w, box["y"] + y * box["height"] / h)


@pytest.mark.browser
@pytest.mark.slow
def test_participant_takes_whole_survey(build, tmp_path):
    assert Path(CHROMIUM).is_file(), f"{CHROMIUM} missing: install Debian's chromium (apt-get install -y chromium)"
    from playwright.sync_api import sync_playwright

    study = load_study(build / "videos")
    robot = {}
    with open(build / "videos" / "arrows.csv", newline="") as f:
        for r in csv.DictReader(f):
            if int(r["agent_id"]) == ROBOT_ID:
                robot[r["video_id"]] = int(r["arrow"])
    db = tmp_path / "b.sqlite"
    store = Store(db, study, seed=21)
    errors = []
    with running_server(create_app(study, store, build / "survey")) as url, sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        page = browser.new_page(viewport={"width": 1100, "height": 900})
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        page.goto(url + "/")
        page.get_by_role("button", name="Next").click()
        assert "cannot pause" in page.content()
        page.get_by_role("button", name="Next").click()
        page.get_by_role("button", name="I agree").click()
        page.select_option("select[name=gender]", "prefer_not_to_say")
        page.fill("input[name=age]", "27")
        page.check("input[name=robotics_experience][value='4']")
        page.get_by_role("button", name="Continue").click()
        page.get_by_role("button", name="Start training").click()
        for _ in study.training:
            watch_to_end(page)
            page.get_by_role("button", name="Continue").click()
        page.get_by_role("button", name="Start").click()

        # --- part 2; the first robot video: point at the robot (after a correction)
        picked = {}
        interrupted = None
        for i in range(len(study.part2)):
            # once a video plays, the previous answer is stored: the first unanswered trial is this one
            wait_js(page, VIDEO + " && " + VIDEO + ".currentTime > 0")
            vid = next_trial(url, page, 2)["video_id"]
            if i == 2:
                # reload while this video plays: it must not be shown again
                page.reload()
                wait_js(page, "document.body.innerText.includes('interrupted earlier')")
                assert page.evaluate("() => " + VIDEO) is None
                interrupted = vid
                page.get_by_role("button", name="No").click()
                wait_js(page, "!document.body.innerText.includes('interrupted earlier')")
                continue
            watch_to_end(page)
            if vid in robot and not picked:
                page.get_by_role("button", name="Yes").click()
                wait_js(page, "document.getElementById('tw-frameclick-canvas') && "
                              "document.getElementById('tw-frameclick-canvas').dataset.ready")
                lf = study.last_frame[vid]
                k = lf.arrows.index(robot[vid])
                j = next(j for j in range(len(lf.arrows)) if j != k)
                click_video_px(page, lf.x[j], lf.y[j])          # wrong arrow first ...
                assert page.evaluate("() => document.getElementById('tw-frameclick-canvas').dataset.arrow") \
                    == str(lf.arrows[j])
                click_video_px(page, lf.x[k] + 2, lf.y[k] - 2)  # ... then corrected
                assert page.evaluate("() => document.getElementById('tw-frameclick-canvas').dataset.arrow") \
                    == str(robot[vid])
                page.get_by_role("button", name="Confirm").click()
                picked[vid] = robot[vid]
            else:
                page.get_by_role("button", name="No").click()
            wait_js(page, "!document.getElementById('tw-frameclick-canvas')")
        assert picked, "the fabricated set has robot videos in part 2"

        # --- part 3
        page.get_by_role("button", name="Start").click()
        for i in range(len(study.part3)):
            watch_to_end(page)
            if i == 1:  # leaving the window is recorded with the trial it happened in
                page.evaluate("() => { window.dispatchEvent(new Event('blur')); window.dispatchEvent(new Event('focus')); }")
            page.get_by_role("button", name="Yes" if i % 2 == 0 else "No").click()
            page.check(f"input[name='Q0'][value='{i % 5}']")
            page.click("#jspsych-survey-likert-next")
            if i + 1 < len(study.part3):
                wait_js(page, "!document.getElementById('jspsych-survey-likert-next')")
        wait_js(page, "document.getElementById('tw-done')")
        assert state(url, page)["completed"] is True
        browser.close()
    store.close()
    assert not [e for e in errors if "Content Security Policy" in e or "Uncaught" in e], errors

    con = sqlite3.connect(db)
    rows = con.execute("SELECT part, position, video_id, weird, weird_agent, naturalness, resumed, answered_at FROM answers"
                       " ORDER BY part, position").fetchall()
    assert len(rows) == len(study.part2) + len(study.part3)
    by_vid = {r[2]: r for r in rows if r[0] == 2}
    for v, arrow in picked.items():
        assert by_vid[v][3] == 1 and by_vid[v][4] == arrow
    assert by_vid[interrupted][6] == 1 and by_vid[interrupted][3] == 0
    # every video started exactly once (the reload did not replay), and each watched one took >= its length
    starts = con.execute("SELECT part, position, started_at, n_requests FROM starts").fetchall()
    assert len(starts) == len(rows) and all(s[3] == 1 for s in starts)
    started = {(s[0], s[1]): s[2] for s in starts}
    for part, pos, v, weird, wa, nat, resumed, at in rows:
        if not resumed:
            assert at - started[(part, pos)] >= 0.9, (part, pos)
    events = con.execute("SELECT type, part, position FROM events WHERE part = 3").fetchall()
    assert ("blur", 3, 2) in events and ("focus", 3, 2) in events
    assert [r[5] for r in rows if r[0] == 3] == [1 + i % 5 for i in range(len(study.part3))]
    con.close()

    from analysis.schema import validate_export

    out = tmp_path / "export"
    export_db(db, out)
    assert validate_export(out / "participants.csv", out / "responses.csv", build / "videos" / "key.csv") == []
    with open(out / "responses.csv", newline="") as f:
        resp = {r["video_id"]: r for r in csv.DictReader(f)}
    for v in picked:
        assert resp[v]["weird_agent_is_robot"] == "1"
    with open(out / "participants.csv", newline="") as f:
        assert list(csv.DictReader(f))[0] == {"participant_id": "P00001", "gender": "prefer_not_to_say",
                                             "age": "27", "robotics_experience": "4", "completed": "true"}


@pytest.mark.browser
def test_js_click_mapping_matches_server(build, tmp_path):
    """The plugin's click frame and nearest-arrow rule agree with the server's on random cases."""
    assert Path(CHROMIUM).is_file(), f"{CHROMIUM} missing: install Debian's chromium (apt-get install -y chromium)"
    import numpy as np
    from playwright.sync_api import sync_playwright

    from survey.study import click_frame, last_frame_positions, nearest_arrow

    rng = np.random.default_rng(4)
    cases = []
    for _ in range(30):
        n_frames = int(rng.integers(5, 40))
        agents = []
        for a in rng.permutation(8)[: int(rng.integers(1, 8))]:
            f0 = int(rng.integers(0, n_frames))
            ln = int(rng.integers(1, n_frames + 5))
            agents.append({"arrow": int(a), "first_frame": f0, "x": rng.uniform(0, 720, ln).round(2).tolist(),
                           "y": rng.uniform(0, 576, ln).round(2).tolist(), "heading": [0.0] * ln})
        vj = {"n_frames": n_frames, "agents": agents}
        clicks = rng.uniform(0, [720, 576], size=(10, 2)).tolist()
        arrows, xs, ys = last_frame_positions(vj)
        cases.append((vj, clicks, click_frame(vj), arrows, [nearest_arrow(arrows, xs, ys, *c) for c in clicks]))
    study = load_study(build / "videos")
    store = Store(tmp_path / "j.sqlite", study, seed=1)
    with running_server(create_app(study, store, build / "survey")) as url, sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        page = browser.new_page()
        page.goto(url + "/")
        got = page.evaluate("""(cases) => cases.map(([vj, clicks]) => {
            const P = jsPsychFrameClick, pos = P.lastFramePositions(vj);
            return [pos.frame, pos.arrows, clicks.map(([x, y]) => P.nearestArrow(pos, x, y).arrow)];
        })""", [[c[0], c[1]] for c in cases])
        browser.close()
    store.close()
    for (vj, clicks, frame, arrows, nearest), (jframe, jarrows, jnearest) in zip(cases, got):
        assert (jframe, jarrows, jnearest) == (frame, arrows, nearest)
