"""Helpers for the survey's tests: one fabricated, built site shared by all test processes."""
from __future__ import annotations

import fcntl
from pathlib import Path

from .build import build_site
from .fabricate import fabricate_video_set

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
