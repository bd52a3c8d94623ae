"""Build the questionnaire site: ``BUILD/survey/`` (index.html, scripts, videos, per-video JSON).

The jsPsych packages come from npm, installed with ``npm ci`` from the committed
``survey/web/package-lock.json`` into ``BUILD/.survey_npm/`` (never into the source tree);
their browser bundles are copied into the site, so nothing is fetched from a CDN at run time.
Videos and their per-video JSON are hard-linked (copied when linking is impossible) from
``BUILD/videos``.  The researcher-only ``key.csv`` and ``arrows.csv`` are never copied.
"""
from __future__ import annotations

import argparse
import hashlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

from pipeline.atomic import atomic_dir
from pipeline.errors import InputError, run_cli
from pipeline.paths import build_dir

from .study import VIDEO_EXTS, load_study

WEB = Path(__file__).resolve().parent / "web"
#: npm package → browser bundle inside it → file name in the site
VENDOR = {
    "jspsych": ("dist/index.browser.min.js", "jspsych.js"),
    "@jspsych/plugin-video-button-response": ("dist/index.browser.min.js", "plugin-video-button-response.js"),
    "@jspsych/plugin-survey-likert": ("dist/index.browser.min.js", "plugin-survey-likert.js"),
    "@jspsych/plugin-survey-html-form": ("dist/index.browser.min.js", "plugin-survey-html-form.js"),
    "@jspsych/plugin-preload": ("dist/index.browser.min.js", "plugin-preload.js"),
    "@jspsych/plugin-html-button-response": ("dist/index.browser.min.js", "plugin-html-button-response.js"),
    "@jspsych/plugin-instructions": ("dist/index.browser.min.js", "plugin-instructions.js"),
}
VENDOR_CSS = ("jspsych", "css/jspsych.css", "jspsych.css")


def npm_install(build: Path, *, npm: str = "npm") -> Path:
    """``npm ci`` from the committed lock file into ``build/.survey_npm``; skipped when up to date."""
    lock = WEB / "package-lock.json"
    if not lock.is_file():
        raise InputError("lock file missing", path=lock)
    digest = hashlib.sha256(lock.read_bytes() + (WEB / "package.json").read_bytes()).hexdigest()
    work = build / ".survey_npm"
    stamp = work / ".lock.sha256"
    if stamp.is_file() and stamp.read_text() == digest and (work / "node_modules" / "jspsych").is_dir():
        return work / "node_modules"
    if shutil.which(npm) is None:
        raise InputError(f"{npm!r} not found: install Node.js 20 and npm", field="npm")
    work.mkdir(parents=True, exist_ok=True)
    for f in ("package.json", "package-lock.json"):
        shutil.copyfile(WEB / f, work / f)
    # --prefer-offline: packages already in npm's cache (integrity-checked against the lock) are not
    # re-fetched, so a rebuild works without the registry; no scripts run, nothing is written to WEB
    proc = subprocess.run([npm, "ci", "--prefer-offline", "--ignore-scripts", "--no-audit", "--no-fund",
                           "--update-notifier=false", "--loglevel=error"],
                          cwd=work, capture_output=True, text=True)
    if proc.returncode != 0:
        last = (proc.stderr.strip().splitlines() or [f"exit status {proc.returncode}"])[-1]
        raise InputError(f"npm ci failed: {last}", path=lock)
    stamp.write_text(digest)
    return work / "node_modules"


def _link(src: Path, dst: Path) -> None:
    dst.parent.mkdir(parents=True, exist_ok=True)
    try:
        os.link(src, dst)
    except OSError:
        shutil.copyfile(src, dst)


def build_site(build: str | Path, *, npm: str = "npm") -> Path:
    """Build ``build/survey`` atomically and return its path."""
    build = Path(build)
    videos = build / "videos"
    study = load_study(videos)
    modules = npm_install(build, npm=npm)
    with atomic_dir(build / "survey") as site:
        vendor = site / "assets" / "vendor"
        vendor.mkdir(parents=True)
        for pkg, (rel, name) in VENDOR.items():
            shutil.copyfile(modules / pkg / rel, vendor / name)
        shutil.copyfile(modules / VENDOR_CSS[0] / VENDOR_CSS[1], vendor / VENDOR_CSS[2])
        for f in (WEB / "src").iterdir():
            if f.suffix in (".js", ".css"):
                shutil.copyfile(f, site / "assets" / f.name)
        shutil.copyfile(WEB / "index.html", site / "index.html")
        for s, ids in (("part2", study.part2), ("part3", study.part3), ("training", study.training)):
            for vid in ids:
                for ext in VIDEO_EXTS:
                    _link(videos / s / f"{vid}.{ext}", site / "videos" / s / f"{vid}.{ext}")
        for vid in study.part2:  # arrow positions are needed only for the part-2 click
            _link(videos / f"{vid}.json", site / "videos" / f"{vid}.json")
    return build / "survey"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m survey build", description=__doc__.splitlines()[0])
    ap.add_argument("--build", default=None, help="build folder (default $TURINGWALK_BUILD or ./build)")
    ap.add_argument("--npm", default="npm", help="npm executable (default: npm)")
    args = ap.parse_args(argv)
    site = build_site(build_dir(args.build), npm=args.npm)
    print(f"survey site built: {site / 'index.html'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(run_cli(main))
