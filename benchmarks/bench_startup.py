"""Start-up: how long a fresh process takes to import warp_mas and to answer ``--help`` and
``--version`` (target: under 1 s each), beside an empty interpreter, NumPy and Warp measured in
the same run; and a first render with an empty kernel cache against a cached one.

Rows: ``case="startup"``, ``impl`` (what ran), ``seconds`` (best of ``repeats`` fresh
processes, wall clock); ``case="first_run"``, ``impl`` ("empty cache" / "cached"),
``compile_seconds`` and ``propagate_seconds`` as the command line reports them.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

COMMANDS = {
    "python (empty)": ["-c", "pass"],
    "import numpy": ["-c", "import numpy"],
    "import warp": ["-c", "import warp"],
    "import warp_mas": ["-c", "import warp_mas"],
    "warp-mas --help": ["-m", "warp_mas", "--help"],
    "warp-mas --version": ["-m", "warp_mas", "--version"],
}


def fresh_process_seconds(args, repeats: int, env=None) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        subprocess.run([sys.executable, *args], check=True, capture_output=True, env=env, cwd=ROOT)
        best = min(best, time.perf_counter() - start)
    return best


def first_run(env: dict, outdir: str) -> dict:
    done = subprocess.run([sys.executable, "-m", "warp_mas", "render", str(ROOT / "scenes" / "paper_fig14_bulbs.toml"),
                           "-o", outdir, "--device", "cpu"], check=True, capture_output=True, text=True, env=env)
    compiled = re.search(r"compiled Warp kernels in ([0-9.]+) s", done.stdout)
    propagated = re.search(r"propagated .* in ([0-9.]+) s", done.stdout)
    return {"compile_seconds": float(compiled.group(1)) if compiled else 0.0,
            "propagate_seconds": float(propagated.group(1)) if propagated else None}


def run(quick: bool = False, device: str = "cpu"):
    repeats = 3 if quick else 7
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    seconds = {}
    for impl, args in COMMANDS.items():
        seconds[impl] = fresh_process_seconds(args, repeats, env)
        yield dict(case="startup", impl=impl, seconds=seconds[impl], repeats=repeats)
    for impl in ("import warp_mas", "warp-mas --help", "warp-mas --version"):
        yield dict(case="startup", impl="ratio", what=f"{impl} / import warp",
                   ratio=seconds[impl] / seconds["import warp"], seconds=seconds[impl], target="< 1 s")
    with tempfile.TemporaryDirectory() as tmp:
        cold = dict(env, WARP_CACHE_PATH=os.path.join(tmp, "cache"))
        for impl in ("empty cache", "cached"):
            yield dict(case="first_run", impl=impl, scene="paper_fig14_bulbs", **first_run(cold, os.path.join(tmp, "out")))


if __name__ == "__main__":
    import json

    for row in run(quick="--quick" in sys.argv):
        print(json.dumps(row), flush=True)
