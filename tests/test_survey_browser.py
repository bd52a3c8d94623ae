"""A participant takes the whole survey in Debian's Chromium (Playwright), videos really playing.

Needs /usr/bin/chromium (CI installs it: ``apt-get install -y chromium``); the test fails,
rather than skips, when it is missing.  Uses the shared fabricated study (1 s clips, 6 videos
per part).  Playwright's string predicates use eval, which the site's CSP forbids, so the test
polls with function-evaluations instead (those run outside the page's CSP).
"""
from __future__ import annotations

import csv
import sqlite3
import time
from pathlib import Path

import httpx
import pytest

from survey.app import create_app
from survey.db import Store
from survey.export import export_db
from survey.live import running_server
from survey.study import load_study
from survey.testing import build, robot_arrows  # noqa: F401 (pytest fixture)

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--autoplay-policy=no-user-gesture-required", "--headless", "--no-sandbox", "--disable-gpu",
        "--disable-quic", "--no-first-run", "--disable-background-networking", "--disable-component-update",
        "--disable-sync"]

#: A hang guard only (never a performance limit): generous, for a busy 2-core machine.
HANG_S = 180.0


def wait_js(page, expr: str, timeout: float = HANG_S):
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
    return httpx.get(url + "/api/state", headers={"X-Participant-Token": token}, timeout=HANG_S).json()


def next_trial(url, page, part):
    return next(t for t in state(url, page)[f"part{part}"] if not t["answered"])


#: Injected before the page's scripts: when a survey video starts playing and at every
#: ``timeupdate`` before it ends, note whether an answer button was enabled.  Sampling in the page,
#: at the moment the video plays, keeps the check free of races with how fast this test polls.
PLAYBACK_PROBE = """
window.__twProbe = [];
const twSample = (e) => {
  const v = e.target;
  if (v.id !== "jspsych-video-button-response-stimulus" || v.ended) return;
  if (!v.__twIdx) v.__twIdx = window.__twProbe.push({ playing: 0, enabled: 0, controls: 0 });
  const r = window.__twProbe[v.__twIdx - 1];
  const buttons = document.querySelectorAll("#jspsych-video-button-response-btngroup button");
  r.playing += 1;
  if (!buttons.length || Array.from(buttons).some((b) => !b.disabled)) r.enabled += 1;
  if (v.controls) r.controls += 1;
  // a pause forced on the next video that starts (the test sets the flag): the survey must resume it
  if (e.type === "playing" && window.__twPauseNext) { window.__twPauseNext = false; v.pause(); }
};
document.addEventListener("playing", twSample, true);
document.addEventListener("timeupdate", twSample, true);
"""


def watch_to_end(page):
    """The video autoplays without controls; the answer buttons unlock only at its end."""
    wait_js(page, VIDEO + " && " + VIDEO + ".currentTime > 0")
    wait_js(page, ENDED)
    assert page.evaluate("() => " + VIDEO + ".ended") is True
    probe = page.evaluate("() => " + VIDEO + ".__twIdx === window.__twProbe.length && "
                          "window.__twProbe[window.__twProbe.length - 1]")
    assert probe and probe["playing"] > 0, probe
    assert probe["enabled"] == 0, "answers must wait for the end of the video"
    assert probe["controls"] == 0 and page.evaluate("() => " + VIDEO + ".controls") is False
    assert page.evaluate("() => Array.from(document.querySelectorAll('#jspsych-video-button-response-btngroup "
                         "button')).every(b => !b.disabled)"), "answers unlock at the end of the video"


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
    robot = robot_arrows(build / "videos")
    db = tmp_path / "b.sqlite"
    store = Store(db, study, seed=21)
    errors = []
    with running_server(create_app(study, store, build / "survey")) as url, sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        page = browser.new_page(viewport={"width": 1100, "height": 900})
        page.set_default_timeout(HANG_S * 1000)
        page.add_init_script(PLAYBACK_PROBE)
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        page.goto(url + "/")
        page.get_by_role("button", name="Next").click()
        rules = page.locator(".tw-rules li").all_inner_texts()  # the paper's three rules
        assert len(rules) == 3 and "cannot pause" in rules[0] and "only once" in rules[1] \
            and "without interruptions" in rules[2], rules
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
                # the frozen frame is the video's own last frame (not the drawn fallback)
                wait_js(page, "document.getElementById('tw-frameclick-canvas') && "
                              "document.getElementById('tw-frameclick-canvas').dataset.ready === 'frame'")
                lf = study.last_frame[vid]
                # ... and it is the last frame: every arrow is where the per-video JSON puts it then
                lum = page.evaluate("""(pts) => { const c = document.getElementById('tw-frameclick-canvas');
                    const g = c.getContext('2d');
                    return pts.map(([x, y]) => { const d = g.getImageData(Math.round(x), Math.round(y), 1, 1).data;
                                                 return (d[0] + d[1] + d[2]) / 3; }); }""",
                                    [[x, y] for x, y in zip(lf.x, lf.y)])
                assert all(v > 128 for v in lum), lum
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

        # --- part 3; its first video gets paused as it starts (as a media key would): it plays on
        page.evaluate("() => { window.__twPauseNext = true; }")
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
    assert ("video_paused", 3, 1) in events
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
        # the plugin's simulate() yields the data shape of a real trial, repeatably under jsPsych's seed
        sims = page.evaluate("""async (vj) => {
            const out = [];
            for (const seed of ["a", "a", "b", "c"]) {
                const el = document.createElement("div");
                document.body.appendChild(el);
                const jsPsych = initJsPsych({ display_element: el });
                jsPsych.randomization.setSeed(seed);
                await jsPsych.simulate([{ type: jsPsychFrameClick, stimulus: ["videos/none.mp4"], video_json: vj }],
                                       "data-only");
                out.push(jsPsych.data.get().values()[0]);
                el.remove();
            }
            return out;
        }""", cases[0][0])
        browser.close()
    store.close()
    for (vj, clicks, frame, arrows, nearest), (jframe, jarrows, jnearest) in zip(cases, got):
        assert (jframe, jarrows, jnearest) == (frame, arrows, nearest)
    arrows, xs, ys = last_frame_positions(cases[0][0])
    for d in sims:
        assert {"arrow", "click_x", "click_y", "n_clicks", "rt"} <= set(d), d
        k = arrows.index(d["arrow"])
        assert (d["click_x"], d["click_y"], d["n_clicks"]) == (xs[k], ys[k], 1)
    assert sims[0]["arrow"] == sims[1]["arrow"]  # same seed, same simulated click
