"""The memory estimates of ``warp_mas.memory`` against the measured peak, one JSON line per case.

    python benchmarks/bench_memory.py            # 128^3 grids, 1 to 8 lights, both methods

Each case runs in a fresh process (so its peak resident size, ``ru_maxrss``, is its own): it
builds the scene, compiles the kernels on a tiny grid, then records the peak before and after
``propagate``. ``ratio`` is the estimate over the measured growth: above 1 means the estimate is
an upper bound (refusals err on the safe side), and close to 1 means it refuses little that
would fit. The grid itself exists before the measured part, as it does when ``propagate``
checks.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

CASE = r"""
import json, resource, sys
import numpy as np
import warp_mas as wm
from warp_mas.propagate import check_memory
n, lights, method, per_light = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3], sys.argv[4] == "1"
grid = np.zeros((n, n, n, 3), np.float32)
grid[n // 2:] = 0.3
scene = wm.Scene(grid, [wm.PointLight((1.5 + k % (n - 3), 1.5, 1.5)) for k in range(lights)])
tiny = wm.Scene(np.zeros((4, 4, 4, 3), np.float32), [wm.PointLight((1, 1, 1))] * 2)
wm.propagate(tiny, method, device="cpu", per_light=per_light)  # compile and load the kernels
estimate = check_memory(scene, per_light, "cpu")
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
wm.propagate(scene, method, device="cpu", per_light=per_light)
after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
print(json.dumps({"estimate": estimate, "measured": after - before}))
"""

CASES = [(128, 1, "bresenham", True), (128, 4, "bresenham", True), (128, 1, "exact", True),
         (128, 4, "exact", True), (128, 8, "exact", False), (96, 8, "bresenham", True)]


def main():
    root = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
    env = dict(os.environ, PYTHONPATH=root + os.pathsep + os.environ.get("PYTHONPATH", ""))
    for n, lights, method, per_light in CASES:
        proc = subprocess.run([sys.executable, "-c", CASE, str(n), str(lights), method, "1" if per_light else "0"],
                              capture_output=True, text=True, env=env, check=True)
        row = json.loads(proc.stdout.strip().splitlines()[-1])
        row.update(case="propagate", grid=f"{n}^3", lights=lights, method=method, per_light=per_light,
                   ratio=round(row["estimate"] / max(1, row["measured"]), 2))
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
