"""Every notebook in notebooks/ runs top to bottom, headless, in small mode, and shows pictures;
its executed copy in docs/notebooks/ (what a reader sees on GitHub) is current.

Each notebook is executed with nbclient in a fresh ``python3`` kernel (the kernel spec ipykernel
installs into the environment; jupyter_client runs it with this interpreter), with
``WARP_MAS_NOTEBOOK_SIZE=small``, ``MPLBACKEND=Agg``, ``WARP_MAS_DEVICE=cpu``, the working
directory ``notebooks/`` and a 300 s cell timeout. Needs the ``notebooks`` extra (nbclient,
nbformat, ipykernel); skipped without it.

The published copies are made by ``python notebooks/publish.py`` at full size. "Current" means:
the same cells as the source, executed top to bottom without an error, with today's
``notebooks/_helpers.py``, and the same kinds of output cell by cell (stdout text, pictures,
tables) as the small run executed here; checking that costs no extra execution.
"""

import hashlib
import os
import time
from pathlib import Path

import pytest

from devices import DEVICE

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

NOTEBOOKS = Path(__file__).resolve().parent.parent / "notebooks"
PUBLISHED = NOTEBOOKS.parent / "docs" / "notebooks"
PATHS = sorted(NOTEBOOKS.glob("*.ipynb"))
IMAGE_TYPES = ("image/png", "image/gif")
CELL_TIMEOUT = 300


def test_notebooks_exist():
    names = {p.name for p in PATHS}
    assert {"01_paper_2d.ipynb", "02_voxels_3d.ipynb", "03_animation.ipynb", "04_inverse_design.ipynb"} <= names


@pytest.mark.parametrize("path", PATHS, ids=lambda p: p.stem)
def test_notebook_is_stored_clear(path):
    """Notebooks are committed without outputs, and every one has the size switch."""
    nb = nbformat.read(path, as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code, f"{path.name} has no code cells"
    for k, cell in enumerate(code):
        assert not cell.get("outputs"), f"{path.name}: code cell {k} is stored with outputs (clear them)"
        assert cell.get("execution_count") is None, f"{path.name}: code cell {k} has an execution count"
    assert any('os.environ.get("WARP_MAS_NOTEBOOK_SIZE", "full")' in c.source for c in code), path.name


@pytest.mark.parametrize("path", PATHS, ids=lambda p: p.stem)
def test_notebook_runs_small(path, monkeypatch):
    # Kernel specs inside this environment take precedence over per-user ones.
    monkeypatch.setenv("JUPYTER_PREFER_ENV_PATH", "1")
    env = dict(os.environ, WARP_MAS_NOTEBOOK_SIZE="small", MPLBACKEND="Agg", WARP_MAS_DEVICE=DEVICE)
    nb = nbformat.read(path, as_version=4)
    client = nbclient.NotebookClient(nb, timeout=CELL_TIMEOUT, kernel_name="python3",
                                     resources={"metadata": {"path": str(NOTEBOOKS)}})
    start = time.perf_counter()
    client.execute(env=env)  # raises CellExecutionError, naming the cell, on the first error
    seconds = time.perf_counter() - start

    outputs = [out for cell in nb.cells if cell.cell_type == "code" for out in cell.get("outputs", [])]
    errors = [out for out in outputs if out.get("output_type") == "error"]
    assert not errors, f"{path.name}: {errors[0].get('ename')}: {errors[0].get('evalue')}"
    images = [out for out in outputs if any(t in out.get("data", {}) for t in IMAGE_TYPES)]
    assert images, f"{path.name} showed no image (image/png or image/gif output)"
    assert seconds < 60, f"{path.name} took {seconds:.1f} s in small mode"
    published = nbformat.read(PUBLISHED / path.name, as_version=4)
    assert output_kinds(nb) == output_kinds(published), (
        f"{path.name} now shows other kinds of output than docs/notebooks/{path.name}: "
        "run python notebooks/publish.py")


def output_kinds(nb) -> list[list[str]]:
    """Per code cell, what it shows: ``stdout`` (consecutive chunks as one), and for displays the
    MIME types besides plain text. stderr is left out (it depends on the machine)."""
    cells = []
    for cell in nb.cells:
        if cell.cell_type != "code":
            continue
        kinds = []
        for out in cell.get("outputs", []):
            if out["output_type"] == "stream":
                kind = out["name"]
                if kind == "stderr" or (kinds and kinds[-1] == kind):
                    continue
            elif "data" in out:
                kind = ",".join(sorted(k for k in out["data"] if k != "text/plain")) or "text/plain"
            else:
                kind = out["output_type"]
            kinds.append(kind)
        cells.append(kinds)
    return cells


@pytest.mark.parametrize("path", PATHS, ids=lambda p: p.stem)
def test_published_copy_is_current(path):
    copy = PUBLISHED / path.name
    assert copy.is_file(), f"docs/notebooks/{path.name} is missing: run python notebooks/publish.py"
    source, published = nbformat.read(path, as_version=4), nbformat.read(copy, as_version=4)
    hint = f"docs/notebooks/{path.name} is out of date: run python notebooks/publish.py {path.stem}"
    assert [(c.cell_type, c.source) for c in published.cells] == [(c.cell_type, c.source) for c in source.cells], hint
    meta = published.metadata.get("warp_mas", {})
    helpers = hashlib.sha256((NOTEBOOKS / "_helpers.py").read_bytes()).hexdigest()
    assert meta.get("helpers_sha256") == helpers, hint + " (notebooks/_helpers.py changed)"
    assert meta.get("size") == "full"
    code = [c for c in published.cells if c.cell_type == "code"]
    assert [c.execution_count for c in code] == list(range(1, len(code) + 1)), "not run top to bottom once"
    outputs = [out for c in code for out in c.outputs]
    assert not [out for out in outputs if out.output_type == "error"]
    assert any(t in out.get("data", {}) for out in outputs for t in IMAGE_TYPES), "no pictures published"
