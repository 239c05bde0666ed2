"""Execute the notebooks at full size and publish them, outputs included, in docs/notebooks/.

    python notebooks/publish.py                  # every notebook, on the CPU
    python notebooks/publish.py 03_animation     # one of them

The notebooks in ``notebooks/`` stay stored without outputs (small diffs, nothing to go stale
inside them); ``docs/notebooks/`` holds what a reader sees on GitHub, with pictures. The tests
check that each published copy has exactly the cells of its source, ran top to bottom without
an error, was made with the current ``_helpers.py``, and shows the same kinds of output, cell
by cell, as the small run CI executes. Run this after changing a notebook or its helpers.
"""

from __future__ import annotations

import hashlib
import os
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
PUBLISHED = ROOT / "docs" / "notebooks"


def helpers_digest() -> str:
    return hashlib.sha256((HERE / "_helpers.py").read_bytes()).hexdigest()


def publish(path: Path, device: str = "cpu", timeout: int = 1800) -> Path:
    import nbclient
    import nbformat

    sys.path.insert(0, str(ROOT))
    from warp_mas import __version__

    nb = nbformat.read(path, as_version=4)
    env = dict(os.environ, WARP_MAS_NOTEBOOK_SIZE="full", WARP_MAS_DEVICE=device, MPLBACKEND="Agg",
               JUPYTER_PREFER_ENV_PATH="1", PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    client = nbclient.NotebookClient(nb, timeout=timeout, kernel_name="python3",
                                     resources={"metadata": {"path": str(HERE)}})
    start = time.perf_counter()
    client.execute(env=env)
    for cell in nb.cells:
        cell.metadata.pop("execution", None)  # timestamps: noise in every diff
    nb.metadata["warp_mas"] = {"source": f"notebooks/{path.name}", "version": __version__, "size": "full",
                               "device": device, "helpers_sha256": helpers_digest()}
    PUBLISHED.mkdir(parents=True, exist_ok=True)
    out = PUBLISHED / path.name
    temp = out.with_name(f".{out.name}.tmp")
    nbformat.write(nb, temp)
    temp.replace(out)
    print(f"{out.relative_to(ROOT)}: {time.perf_counter() - start:.1f} s, {out.stat().st_size / 1e6:.2f} MB", flush=True)
    return out


def main(argv: list[str]) -> int:
    names = argv or [p.stem for p in sorted(HERE.glob("*.ipynb"))]
    for name in names:
        publish(HERE / f"{Path(name).stem}.ipynb")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
