"""Helpers for the survey's tests: one fabricated, built site shared by all test processes.

The test modules import the pytest fixtures :func:`build` (the built fabricated study) and
:func:`study` (its :class:`~survey.study.Study`) from here.
"""
from __future__ import annotations

import csv
import fcntl
import os
from pathlib import Path

import pytest

from pipeline.paths import ROBOT_ID

from .build import build_site
from .fabricate import fabricate_video_set
from .study import Study, load_study

#: The fabricated study the tests use: 2 videos per condition and part (6 per part), 1 s clips.
TEST_SET = {"n_per_condition": 2, "n_training": 1, "seconds": 1.0, "fps": 10, "seed": 7}


def shared_build(root: str | Path) -> Path:
    """Fabricate videos and build the site under ``root/survey_build`` once (file-locked for xdist)."""
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    build = root / "survey_build"
    with open(root / "survey_build.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (build / "survey" / "index.html").is_file():
            fabricate_video_set(build, **TEST_SET)
            build_site(build)
    return build


@pytest.fixture(scope="session")
def build(tmp_path_factory) -> Path:
    """:func:`shared_build` in the pytest session's temp folder (one for all xdist workers)."""
    base = tmp_path_factory.getbasetemp()
    # under xdist basetemp is per worker; its parent is per session and shared by all workers
    return shared_build(base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base)


@pytest.fixture(scope="session")
def study(build) -> Study:
    return load_study(build / "videos")


def robot_arrows(videos_dir: str | Path) -> dict[str, int]:
    """``video_id -> arrow`` of the robot, read straight from the render stage's arrows.csv."""
    with open(Path(videos_dir) / "arrows.csv", newline="") as f:
        return {r["video_id"]: int(r["arrow"]) for r in csv.DictReader(f) if int(r["agent_id"]) == ROBOT_ID}
