"""Load test of the survey server: N simulated participants complete it concurrently over HTTP.

``python -m survey.bench --build BUILD`` starts ``python -m survey serve`` on 127.0.0.1 (a
separate process, fresh database), runs ``--participants`` (default 100) asyncio clients that
each go through the whole API (start → demographics → training → every part-2 and part-3
trial: trial_start then answer, plus blur/focus events and one deliberately retried answer),
then checks the database: every answer sent is stored exactly once (zero lost, zero
duplicated).  Latencies of ``/api/answer`` are summarised (p50/p95/p99/max) in
``BUILD/bench/survey.json``.  If ``BUILD/videos/key.csv`` is missing, a small fabricated study
(7 videos per condition and part, as in the paper) is used and the JSON says so.
The run is bounded: each client sends a fixed number of requests; a global timeout stops it.
"""
from __future__ import annotations

import argparse
import asyncio
import json
import os
import sqlite3
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from pipeline.atomic import write_text
from pipeline.errors import run_cli
from pipeline.paths import build_dir

from .study import Study, load_study, nearest_arrow


def participant_answers(study: Study, orders: dict, rng: np.random.Generator) -> list[dict]:
    """Random but valid answers for one participant's trials, in order (pure)."""
    out = []
    for part in (2, 3):
        for pos, vid in enumerate(orders[f"part{part}"], start=1):
            a = {"part": part, "position": pos, "video_id": vid, "rt_ms": int(rng.integers(200, 5000))}
            if part == 2:
                a["weird"] = int(rng.random() < 0.4)
                if a["weird"]:
                    lf = study.last_frame[vid]
                    k = int(rng.integers(len(lf.arrows)))
                    # a click near an arrow, inside the frame; the answer is the arrow nearest to it
                    cx = float(np.clip(lf.x[k] + rng.normal(0, 3), 0, lf.width))
                    cy = float(np.clip(lf.y[k] + rng.normal(0, 3), 0, lf.height))
                    a.update(weird_agent=nearest_arrow(lf.arrows, lf.x, lf.y, cx, cy), click_x=cx, click_y=cy)
            else:
                a["judged_human"] = int(rng.random() < 0.6)
                a["naturalness"] = int(rng.integers(1, 6))
            out.append(a)
    return out


async def _participant(client, study: Study, seed: int, i: int, latencies: list, sent: dict, think_ms: float,
                       counts: list):
    rng = np.random.default_rng([seed, i])
    r = await client.post("/api/start", json={"consent": True})
    r.raise_for_status()
    token = r.json()["token"]
    h = {"X-Participant-Token": token}
    count = [2]  # start + state
    counts.append(count)

    async def post(path, body):
        count[0] += 1
        r = await client.post(path, json=body, headers=h)
        if r.status_code != 200:
            raise RuntimeError(f"{path} {body} -> {r.status_code} {r.text}")
        return r.json()

    await post("/api/demographics", {"gender": ["female", "male", "other"][i % 3], "age": 20 + i % 50,
                                     "robotics_experience": 1 + i % 5})
    await post("/api/training_done", {})
    state = (await client.get("/api/state", headers=h)).json()
    pid = state["participant_id"]
    answers = participant_answers(study, {"part2": [t["video_id"] for t in state["part2"]],
                                          "part3": [t["video_id"] for t in state["part3"]]}, rng)
    retry_at = int(rng.integers(len(answers)))
    for k, a in enumerate(answers):
        if think_ms:  # watching the video and answering
            await asyncio.sleep(think_ms / 1000.0 * rng.uniform(0.5, 1.5))
        await post("/api/trial_start", {"part": a["part"], "position": a["position"], "video_id": a["video_id"]})
        if k % 7 == 0:
            await post("/api/event", {"type": "blur", "part": a["part"], "position": a["position"], "t_ms": k})
        t0 = time.perf_counter()
        res = await post("/api/answer", a)
        latencies.append(time.perf_counter() - t0)
        if res.get("duplicate"):
            raise RuntimeError("a first answer was taken for a duplicate")
        if k == retry_at:  # a client retrying after a lost acknowledgement
            res = await post("/api/answer", a)
            if not res.get("duplicate"):
                raise RuntimeError("a retried answer was not recognised as a duplicate")
        sent[(pid, a["part"], a["position"])] = a


async def run_load(base_url: str, study: Study, n: int, *, seed: int = 0, timeout_s: float = 600.0,
                   think_ms: float = 0.0) -> dict:
    """Run ``n`` concurrent simulated participants against ``base_url``; return what was sent."""
    import httpx

    latencies: list[float] = []
    sent: dict = {}
    counts: list[list[int]] = []
    limits = httpx.Limits(max_connections=n, max_keepalive_connections=n)
    t0 = time.perf_counter()
    async with httpx.AsyncClient(base_url=base_url, limits=limits, timeout=60.0) as client:
        await asyncio.wait_for(asyncio.gather(*(_participant(client, study, seed, i, latencies, sent, think_ms, counts)
                                                for i in range(n))), timeout_s)
    n_requests = sum(c[0] for c in counts)
    return {"latencies": latencies, "sent": sent, "seconds": time.perf_counter() - t0, "requests": n_requests}


def check_db(db: str | Path, sent: dict) -> dict:
    """Compare the stored answers with those sent: counts of lost, duplicated and altered rows."""
    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    rows = con.execute("SELECT p.participant_id, a.part, a.position, a.video_id, a.weird, a.weird_agent,"
                       " a.judged_human, a.naturalness FROM answers a JOIN participants p USING (seq)").fetchall()
    n_completed = con.execute("SELECT COUNT(*) FROM participants WHERE completed_at IS NOT NULL").fetchone()[0]
    con.close()
    stored: dict = {}
    duplicated = 0
    for pid, part, pos, vid, weird, wa, jh, nat in rows:
        k = (pid, part, pos)
        duplicated += k in stored
        stored[k] = (vid, weird, wa, jh, nat)
    lost = sum(k not in stored for k in sent)
    altered = sum(1 for k, a in sent.items() if k in stored and stored[k] != (
        a["video_id"], a.get("weird"), a.get("weird_agent"), a.get("judged_human"), a.get("naturalness")))
    return {"sent": len(sent), "stored": len(rows), "lost": lost, "duplicated": duplicated, "altered": altered,
            "unexpected": sum(k not in sent for k in stored), "completed_participants": n_completed}


def summarize(latencies: list[float]) -> dict:
    a = np.asarray(latencies) * 1000.0
    return {"n": int(a.size), "p50_ms": float(np.percentile(a, 50)), "p95_ms": float(np.percentile(a, 95)),
            "p99_ms": float(np.percentile(a, 99)), "max_ms": float(a.max()), "mean_ms": float(a.mean())}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m survey.bench", description=__doc__.splitlines()[0])
    ap.add_argument("--build", default=None, help="build folder (results in BUILD/bench/survey.json)")
    ap.add_argument("--participants", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--timeout", type=float, default=600.0, help="stop after this many seconds")
    ap.add_argument("--think-ms", type=float, default=0.0,
                    help="mean pause per trial (default 0: every client hammers the server, the worst case)")
    args = ap.parse_args(argv)
    from .build import build_site
    from .fabricate import fabricate_key_only
    from .live import free_port

    build = build_dir(args.build)
    with tempfile.TemporaryDirectory(prefix="survey_bench_") as tmp:
        tmp = Path(tmp)
        if (build / "videos" / "key.csv").is_file() and (build / "survey" / "index.html").is_file():
            site_build, fabricated = build, False
        else:
            site_build, fabricated = tmp / "build", True
            fabricate_key_only(site_build, n_per_condition=7, seed=args.seed)
            build_site(site_build)
        study = load_study(site_build / "videos", need_files=False)
        db = tmp / "bench.sqlite"
        port = free_port()
        proc = subprocess.Popen([sys.executable, "-m", "survey", "serve", "--host", "127.0.0.1", "--port", str(port),
                                 "--db", str(db), "--build", str(site_build), "--log-level", "warning"])
        try:
            import httpx

            deadline = time.monotonic() + 30
            while True:
                try:
                    if httpx.get(f"http://127.0.0.1:{port}/index.html", timeout=1).status_code == 200:
                        break
                except httpx.TransportError:
                    pass
                if time.monotonic() > deadline or proc.poll() is not None:
                    raise RuntimeError("survey server did not start")
                time.sleep(0.1)
            res = asyncio.run(run_load(f"http://127.0.0.1:{port}", study, args.participants, seed=args.seed,
                                       timeout_s=args.timeout, think_ms=args.think_ms))
        finally:
            proc.terminate()
            proc.wait(timeout=20)
        check = check_db(db, res["sent"])
    out = {"what": "survey HTTP API load test on 127.0.0.1: concurrent simulated participants",
           "participants": args.participants, "think_ms": args.think_ms, "videos_per_part": [len(study.part2), len(study.part3)],
           "fabricated_study": fabricated, "seconds": res["seconds"],
           "requests_per_s": res["requests"] / res["seconds"],
           # the clients run on the same machine: a busy machine shows up here, not as a server problem
           "loadavg_1min_after": os.getloadavg()[0], "cpus": os.cpu_count(),
           "answer_latency": summarize(res["latencies"]), "db_check": check,
           "ok": check["lost"] == 0 and check["duplicated"] == 0 and check["altered"] == 0
           and check["completed_participants"] == args.participants}
    dest = build / "bench" / "survey.json"
    write_text(dest, json.dumps(out, indent=2) + "\n")
    lat = out["answer_latency"]
    print(f"survey bench: {args.participants} participants, {check['stored']} answers in {res['seconds']:.1f} s, "
          f"lost {check['lost']}, duplicated {check['duplicated']}, p95 answer latency {lat['p95_ms']:.1f} ms "
          f"→ {dest}", file=sys.stderr)
    return 0 if out["ok"] else 1


if __name__ == "__main__":
    raise SystemExit(run_cli(main))
