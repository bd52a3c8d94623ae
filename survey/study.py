"""The study the survey runs: which videos exist, in which part, and what they show.

Reads the researcher-only files written by the render stage (``BUILD/videos/key.csv``,
``BUILD/videos/arrows.csv``) and the per-video JSON (arrow positions per frame).  The server
keeps these in memory to validate answers and to export them; none of the researcher-only
content is ever served to participants.

The number of videos per part is whatever the key lists (the paper uses 21 = 3 conditions × 7);
tests use fewer.
"""
from __future__ import annotations

import csv
import hashlib
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

# the key's and arrows' columns and sets: one definition, beside the export validator that reads them too
from analysis.schema import ARROW_COLUMNS, KEY_COLUMNS
from analysis.schema import KEY_SETS as SETS
from pipeline.errors import InputError, read_json
from pipeline.paths import CONDITIONS, ROBOT_ID

#: Video ids appear in URLs and HTML: restrict them to a harmless alphabet.
VIDEO_ID_RE = re.compile(r"^[A-Za-z0-9_-]{1,64}$")
#: Both encodings are offered; the browser plays the first one it supports.
VIDEO_EXTS = ("mp4", "webm")


@dataclass(frozen=True)
class LastFrame:
    """Arrow positions on the frame the participant clicks on (see :func:`click_frame`)."""

    width: int
    height: int
    fps: float
    n_frames: int
    arrows: tuple[int, ...]
    x: tuple[float, ...]
    y: tuple[float, ...]


@dataclass
class Study:
    """Everything the server needs to know about the videos (researcher view)."""

    part2: list[str]
    part3: list[str]
    training: list[str]
    condition: dict[str, str]
    target_agent: dict[str, int | None]
    #: (video_id, arrow) -> dataset agent id (ROBOT_ID for the robot)
    arrow_agent: dict[tuple[str, int], int]
    last_frame: dict[str, LastFrame] = field(default_factory=dict)
    fingerprint: str = ""

    def part_ids(self, part: int) -> list[str]:
        return self.part2 if part == 2 else self.part3

    def is_robot(self, video_id: str, arrow: int) -> bool:
        return self.arrow_agent.get((video_id, arrow)) == ROBOT_ID

    def to_json(self) -> dict:
        return {
            "part2": self.part2, "part3": self.part3, "training": self.training,
            "condition": self.condition, "target_agent": self.target_agent,
            "arrow_agent": [[v, a, g] for (v, a), g in sorted(self.arrow_agent.items())],
            "last_frame": {v: lf.__dict__ | {"arrows": list(lf.arrows), "x": list(lf.x), "y": list(lf.y)}
                           for v, lf in sorted(self.last_frame.items())},
        }

    @classmethod
    def from_json(cls, d: dict) -> "Study":
        lf = {v: LastFrame(width=o["width"], height=o["height"], fps=o["fps"], n_frames=o["n_frames"],
                           arrows=tuple(o["arrows"]), x=tuple(o["x"]), y=tuple(o["y"]))
              for v, o in d["last_frame"].items()}
        s = cls(part2=list(d["part2"]), part3=list(d["part3"]), training=list(d["training"]),
                condition=dict(d["condition"]),
                target_agent={k: v for k, v in d["target_agent"].items()},
                arrow_agent={(v, int(a)): int(g) for v, a, g in d["arrow_agent"]}, last_frame=lf)
        s.fingerprint = _fingerprint(s)
        return s


def _fingerprint(study: Study) -> str:
    blob = json.dumps(study.to_json(), sort_keys=True, separators=(",", ":")).encode()
    return hashlib.sha256(blob).hexdigest()


def click_frame(video_json: dict) -> int:
    """The frame shown frozen for the part-2 click: the last frame on which an arrow is visible.

    Normally the video's last frame; earlier only when every arrow has left before the end.
    An agent entry covers frames ``first_frame .. first_frame + len(x) - 1``.
    """
    last = int(video_json["n_frames"]) - 1
    ends = [int(a["first_frame"]) + len(a["x"]) - 1 for a in video_json["agents"] if len(a["x"])]
    return min(last, max(ends)) if ends else last


def last_frame_positions(video_json: dict) -> tuple[list[int], list[float], list[float]]:
    """Arrows visible on the :func:`click_frame` and their pixel positions."""
    frame = click_frame(video_json)
    arrows, xs, ys = [], [], []
    for a in video_json["agents"]:
        k = frame - int(a["first_frame"])
        if 0 <= k < len(a["x"]):
            arrows.append(int(a["arrow"]))
            xs.append(float(a["x"][k]))
            ys.append(float(a["y"][k]))
    return arrows, xs, ys


def nearest_arrow(arrows, xs, ys, click_x: float, click_y: float) -> int | None:
    """The arrow nearest to a click (squared Euclidean distance in video pixels).

    Ties go to the lowest arrow index.  The browser plugin (``frame-click.js``) computes the
    same thing with the same arithmetic, and the server re-checks it.
    """
    best, best_d = None, math.inf
    for a, x, y in sorted(zip(arrows, xs, ys)):
        d = (click_x - x) * (click_x - x) + (click_y - y) * (click_y - y)
        if d < best_d:
            best, best_d = a, d
    return best


def _read_csv(path: Path, columns: tuple[str, ...]) -> list[tuple[int, dict]]:
    if not path.is_file():
        raise InputError("file not found (run `python -m render --build BUILD` first)", path=path)
    with path.open(newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        header = reader.fieldnames or []
        missing = [c for c in columns if c not in header]
        if missing:
            raise InputError(f"missing column(s) {missing}", path=path, line=1, field=missing[0])
        rows = []
        for row in reader:
            line = reader.line_num  # the file's line (blank lines are skipped by the reader)
            if None in row:
                raise InputError(f"{len(row[None])} more field(s) than the header", path=path, line=line,
                                 field=header[-1])
            short = [c for c in header if row[c] is None]
            if short:
                raise InputError("fewer fields than the header", path=path, line=line, field=short[0])
            rows.append((line, row))
        return rows


def _int_cell(row: dict, column: str, path: Path, line: int) -> int:
    try:
        return int(row[column])
    except ValueError:
        raise InputError(f"must be an integer, got {row[column]!r}", path=path, line=line, field=column) from None


def load_study(videos_dir: str | Path, *, need_files: bool = True) -> Study:
    """Read key.csv, arrows.csv and the per-video JSON under ``videos_dir``.

    Raises :class:`InputError` naming file, line and field for anything inconsistent.
    """
    videos_dir = Path(videos_dir)
    key_path, arrows_path = videos_dir / "key.csv", videos_dir / "arrows.csv"
    part2, part3, training = [], [], []
    condition, target = {}, {}
    for line, row in _read_csv(key_path, KEY_COLUMNS):
        vid = row["video_id"]
        if not VIDEO_ID_RE.match(vid or ""):
            raise InputError(f"video id {vid!r} must match {VIDEO_ID_RE.pattern}", path=key_path, line=line, field="video_id")
        if vid in condition or vid in training:
            raise InputError(f"duplicate video id {vid!r}", path=key_path, line=line, field="video_id")
        s = row["set"]
        if s not in SETS:
            raise InputError(f"set {s!r} not one of {SETS}", path=key_path, line=line, field="set")
        if s == "training":
            training.append(vid)
            continue
        if row["condition"] not in CONDITIONS:
            raise InputError(f"condition {row['condition']!r} not one of {CONDITIONS}", path=key_path, line=line, field="condition")
        t = row["target_agent"].strip()
        if s == "part3" and not t.isdigit():
            raise InputError(f"part3 video needs an integer target_agent, got {t!r}", path=key_path, line=line, field="target_agent")
        condition[vid] = row["condition"]
        target[vid] = int(t) if t.isdigit() else None
        (part2 if s == "part2" else part3).append(vid)
    if not part2 or not part3:
        raise InputError("key lists no part2 or no part3 videos", path=key_path, field="set")
    if len(part2) > 99 or len(part3) > 99:
        raise InputError("more than 99 videos in a part", path=key_path, field="set")
    arrow_agent = {}
    for line, row in _read_csv(arrows_path, ARROW_COLUMNS):
        vid = row["video_id"]
        if vid not in condition and vid not in training:
            raise InputError(f"video id {vid!r} not in key.csv", path=arrows_path, line=line, field="video_id")
        arrow, agent = (_int_cell(row, c, arrows_path, line) for c in ("arrow", "agent_id"))
        if (vid, arrow) in arrow_agent:
            raise InputError(f"arrow {arrow} of {vid} listed twice", path=arrows_path, line=line, field="arrow")
        arrow_agent[(vid, arrow)] = agent
    last = {}
    for vid in part2 + part3:
        jpath = videos_dir / f"{vid}.json"
        vj = read_json(jpath, missing="per-video JSON missing")
        try:
            arrows, xs, ys = last_frame_positions(vj)
            last[vid] = LastFrame(width=int(vj["width"]), height=int(vj["height"]), fps=float(vj["fps"]),
                                  n_frames=int(vj["n_frames"]), arrows=tuple(arrows), x=tuple(xs), y=tuple(ys))
        except KeyError as err:
            raise InputError("required key missing", path=jpath, field=str(err.args[0])) from None
        except (ValueError, TypeError) as err:
            raise InputError(f"malformed per-video JSON: {err}", path=jpath) from None
        if not arrows:
            raise InputError("no arrow in the video", path=jpath, field="agents")
        for a in arrows:
            if (vid, a) not in arrow_agent:
                raise InputError(f"arrow {a} of {vid} missing from arrows.csv", path=arrows_path, field="arrow")
    if need_files:
        for s, ids in (("part2", part2), ("part3", part3), ("training", training)):
            for vid in ids:
                for ext in VIDEO_EXTS:
                    p = videos_dir / s / f"{vid}.{ext}"
                    if not p.is_file():
                        raise InputError("video file missing", path=p)
    study = Study(part2=part2, part3=part3, training=training, condition=condition,
                  target_agent=target, arrow_agent=arrow_agent, last_frame=last)
    study.fingerprint = _fingerprint(study)
    return study
