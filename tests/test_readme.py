"""The README's Python examples run as written (the first two: the tour and the 3D example)."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def python_blocks():
    text = (ROOT / "README.md").read_text()
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def test_readme_starts_with_the_two_commands():
    text = (ROOT / "README.md").read_text()
    commands = re.findall(r"```bash\n(.*?)```", text, flags=re.S)
    assert "warp-mas render scenes/" in commands[0] and "pip install" in commands[0]
    assert "python -m pytest" in commands[1]
    ci = (ROOT / ".ci" / "run").read_text()
    assert commands[1].strip().split("&&")[-1].strip() in ci


def test_readme_examples_run(tmp_path, monkeypatch):
    """The tour and the 3D example, in one namespace as a reader would run them."""
    (tmp_path / "scenes").symlink_to(ROOT / "scenes")
    monkeypatch.chdir(tmp_path)
    namespace = {}
    for index, code in enumerate(python_blocks()[:2]):
        exec(compile(code, f"README.md python block {index}", "exec"), namespace)
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["room.exr", "room.nvdb"]
    assert namespace["image"].shape == (512, 512, 3)
    assert namespace["preview"].shape == (64 * 6, 96 * 6, 3) and namespace["preview"].dtype.name == "uint8"
