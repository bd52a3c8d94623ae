"""Shared fixtures.

``extracted_build`` — a build folder with every supported scene extracted (tracks, scene
folders, rerun recordings), made once per test session.  Under pytest-xdist the workers share
one copy (a file lock makes the first worker build it while the others wait).  Set
``TURINGWALK_TEST_BUILD=DIR`` to use (and, if needed, fill) a fixed folder instead — handy
while iterating; it is re-extracted whenever its stamp is missing.
"""
from __future__ import annotations

import fcntl
import json
import os
from pathlib import Path

import pytest

_STAMP = ".extracted.json"


def _extract_once(dest: Path) -> Path:
    from pipeline.extract import extract

    dest.mkdir(parents=True, exist_ok=True)
    with open(dest.parent / f".{dest.name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            if not (dest / _STAMP).is_file():
                rep = extract(dest, progress=False)
                (dest / _STAMP).write_text(json.dumps({"seconds": rep["seconds"],
                                                       "scenes": sorted(rep["scenes"])}))
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
    return dest


@pytest.fixture(scope="session")
def extracted_build(tmp_path_factory) -> Path:
    """Path of a build folder holding all supported scenes, extracted from the registry data."""
    fixed = os.environ.get("TURINGWALK_TEST_BUILD")
    if fixed:
        return _extract_once(Path(fixed))
    if os.environ.get("PYTEST_XDIST_WORKER"):
        # basetemp is per worker; its parent is per session and shared by all workers
        return _extract_once(tmp_path_factory.getbasetemp().parent / "extracted_build")
    return _extract_once(tmp_path_factory.mktemp("extracted_build"))


@pytest.fixture(scope="session")
def ucy_eth_root() -> Path:
    """The verified ucy-eth data folder (from the registry)."""
    from scenes.data import dataset_root

    return dataset_root("ucy-eth")


@pytest.fixture()
def study_build(tmp_path, extracted_build):
    """Factory: ``study_build(experiments)`` → ``(build, config)``, a fresh build folder that shares
    the session's extracted scenes (read-only symlinks) and an experiment config holding
    ``experiments`` (a list of dicts), one per line as the committed config is."""

    def make(experiments: list[dict]) -> tuple[Path, Path]:
        b = tmp_path / "build"
        b.mkdir()
        for sub in ("scenes", "tracks"):
            os.symlink(extracted_build / sub, b / sub)
        cfg = tmp_path / "experiments.json"
        cfg.write_text('{\n  "experiments": [\n' + ",\n".join("    " + json.dumps(e) for e in experiments)
                       + "\n  ]\n}\n")
        return b, cfg

    return make
