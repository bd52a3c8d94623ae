"""``python -m pipeline.bench --build BUILD``: stage-1/2 speed measurements → BUILD/bench/*.json.

Runs each bench module in turn: extraction time, replanning latency of the GT planner,
and the wall time of all 21 runs.
"""
from __future__ import annotations

import argparse
import importlib
import sys

BENCHES = ("pipeline.bench_extract", "pipeline.bench_planner", "pipeline.bench_simulate")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m pipeline.bench", description=__doc__)
    parser.add_argument("--build", default=None, help="build folder (default: build/)")
    args = parser.parse_args(argv)
    extra = [] if args.build is None else ["--build", args.build]
    status = 0
    for name in BENCHES:
        print(f"== {name}", file=sys.stderr)
        status |= int(importlib.import_module(name).main(extra) or 0)
    return status


if __name__ == "__main__":
    sys.exit(main())
