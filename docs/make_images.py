"""Regenerate docs/images/ and docs/gallery.md from the bundled scenes, with the command line.

    python docs/make_images.py [--device cpu]

Every 2D scene is drawn by ``warp-mas render`` (``<stem>.png``), every 3D scene by
``warp-mas view`` (``<stem>_view.png``), Figs. 12 and 13 also by ``warp-mas compare``
(``<stem>_compare.png``). The gallery's captions are the first comment paragraph of each scene
file.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from warp_mas.cli import main  # noqa: E402
from warp_mas.scenefile import load_scene  # noqa: E402

IMAGES = ROOT / "docs" / "images"
COMPARED = ("paper_fig12_opaque", "paper_fig13_semiopaque")


def caption(path: Path) -> str:
    """The scene file's opening comment, as one paragraph."""
    lines = []
    for line in path.read_text().splitlines():
        if not line.startswith("#"):
            break
        lines.append(line.lstrip("# ").rstrip())
    return " ".join(l for l in lines if l)


def render_all(device: str | None) -> list[tuple[Path, list[str]]]:
    IMAGES.mkdir(parents=True, exist_ok=True)
    extra = ["--device", device] if device else []
    made = []
    with tempfile.TemporaryDirectory() as tmp:
        for path in sorted((ROOT / "scenes").glob("*.toml"), key=lambda p: (p.stem.startswith("anim"),
                                                                              not p.stem.startswith("paper"), p.stem)):
            scene = load_scene(path)
            command = "render" if scene.ndim == 2 else "view"
            if main([command, str(path), "-o", tmp] + extra) != 0:
                raise SystemExit(f"{command} {path} failed")
            names = [f"{path.stem}.png" if scene.ndim == 2 else f"{path.stem}_view.png"]
            if path.stem in COMPARED:
                if main(["compare", str(path), "-o", tmp] + extra) != 0:
                    raise SystemExit(f"compare {path} failed")
                names.append(f"{path.stem}_compare.png")
            for name in names:
                shutil.copyfile(Path(tmp) / name, IMAGES / name)
            made.append((path, names))
    return made


def write_gallery(made) -> Path:
    out = ["# Gallery", "",
           "Every bundled scene as the command line draws it (`python docs/make_images.py` makes these",
           "pictures again). 2D scenes: `warp-mas render`, the shading with its objects drawn in their",
           "colours (opaque green, semi-opaque in the colour they let through) and the lights marked as discs",
           "in their colour (white lights pale yellow); lit is light white, penumbra grey, umbra black. 3D",
           "scenes: `warp-mas view`, the scene's camera, surfaces in their own colours. Figs. 12 and 13 also",
           "show `warp-mas compare`: shadow mapping, shadow volumes, light ray-casting and the difference",
           "of the last two.", ""]
    for path, names in made:  # the paper's figures first, then the other scenes, animations last
        out += [f"## {path.stem}", "", caption(path), "", f"`scenes/{path.name}`", ""]
        out += [f"![{name}](images/{name})" for name in names]
        out.append("")
    target = ROOT / "docs" / "gallery.md"
    target.write_text("\n".join(out))
    return target


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default=None)
    args = parser.parse_args()
    print(f"wrote {write_gallery(render_all(args.device))}")
