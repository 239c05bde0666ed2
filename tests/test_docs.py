"""The repository stands on its own: no file points at notes outside it, and the links between
the Markdown files lead somewhere."""

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
#: Names of team notes that live outside the repository (spelled in pieces so that this file
#: does not match itself).
OUTSIDE = ["CONVENTIONS" + ".md", "WARP_NOTES" + ".md", "ARCHITECTURE" + ".md", "../" + "shared"]


def tracked_files() -> list[Path]:
    try:
        listed = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard"], cwd=ROOT,
                                capture_output=True, text=True, check=True).stdout.split()
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    return [ROOT / name for name in listed if (ROOT / name).is_file()]


def test_no_file_points_outside_the_repository():
    hits = []
    for path in tracked_files():
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue  # images
        hits += [f"{path.relative_to(ROOT)}: {name}" for name in OUTSIDE if name in text]
    assert not hits, hits


def test_markdown_links_resolve():
    broken = []
    for path in [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]:
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", path.read_text()):
            if re.match(r"[a-z]+://", target):
                continue
            if not (path.parent / target).exists():
                broken.append(f"{path.relative_to(ROOT)} -> {target}")
    assert not broken, broken


def test_docs_cover_what_users_and_contributors_need():
    for name in ("conventions.md", "warp-notes.md", "volumes.md", "design.md", "scene-files.md", "gradients.md"):
        assert (ROOT / "docs" / name).is_file(), name
    volumes = (ROOT / "docs" / "volumes.md").read_text()
    for tool in ("Blender", "Houdini", "ParaView", "napari"):
        assert f"## {tool}" in volumes
