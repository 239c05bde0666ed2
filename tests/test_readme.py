"""The README's Python examples run as written: each block on its own, as a script, in a fresh
working directory (with ``scenes/`` beside it), and no two blocks write the same file.

Warp kernels must live in files (Warp reads their source), so a block runs as
``python block.py`` in a subprocess rather than through ``exec``. A block that imports torch is
skipped when torch is not installed (it is an optional dependency).
"""

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def python_blocks() -> list[str]:
    text = (ROOT / "README.md").read_text()
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


BLOCKS = python_blocks()


def test_readme_starts_with_the_two_commands():
    text = (ROOT / "README.md").read_text()
    commands = re.findall(r"```bash\n(.*?)```", text, flags=re.S)
    assert "warp-mas render scenes/" in commands[0] and "pip install" in commands[0]
    assert "python -m pytest" in commands[1]
    ci = (ROOT / ".ci" / "run").read_text()
    assert commands[1].strip().split("&&")[-1].strip() in ci


def test_readme_has_its_examples():
    joined = "\n".join(BLOCKS)
    for name in ("wm.propagate", "wm.write_exr", "wm.write_vdb", "wm.Propagator", "wm.vjp", "wm.shade_on_tape",
                 "wm.propagate_torch"):
        assert name in joined, f"no README example uses {name}"


def run_block(code: str, index: int, cwd: Path) -> set[str]:
    """Run one block as a script in ``cwd``; return the files it wrote (relative paths)."""
    (cwd / "scenes").symlink_to(ROOT / "scenes")
    script = cwd / f"readme_block_{index}.py"
    script.write_text(code)
    before = {p for p in cwd.rglob("*") if "scenes" not in p.parts}
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")
    done = subprocess.run([sys.executable, script.name], cwd=cwd, capture_output=True, text=True, env=env,
                          timeout=600)
    assert done.returncode == 0, f"README python block {index} failed:\n{code}\n{done.stderr[-3000:]}"
    after = {p for p in cwd.rglob("*") if "scenes" not in p.parts and p.is_file()}
    return {str(p.relative_to(cwd)) for p in after - before if p != script}


@pytest.fixture(scope="module")
def written():
    """Files written by each block that has run, for the check that no two share one."""
    return {}


@pytest.mark.parametrize("index", range(len(BLOCKS)))
def test_readme_block_runs_on_its_own(index, tmp_path, written):
    code = BLOCKS[index]
    if re.search(r"^import torch|^from torch", code, flags=re.M) and importlib.util.find_spec("torch") is None:
        pytest.skip("torch is not installed (optional dependency)")
    files = run_block(code, index, tmp_path)
    for other, theirs in written.items():
        assert not files & theirs, f"README blocks {other} and {index} both write {sorted(files & theirs)}"
    written[index] = files
    expected = {0: {"out/room.exr"}, 1: {"out/room3d.exr", "out/room3d.nvdb", "out/room3d.vdb"}}
    if index in expected:
        assert files == expected[index]
