"""``warp_mas.animate``: keyframed scenes rendered frame by frame with the incremental propagator."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import warp_mas as wm
from warp_mas import animation
from warp_mas.animate import animate, format_frame
from warp_mas.io.exr import read_exr
from warp_mas.scenefile import loads_scene

from devices import DEVICE


SCENE_2D = """
name = "rolling"
[grid]
shape = [32, 40]
background = "haze"
[materials]
haze = [0.01, 0.01, 0.02]
glass = [0.3, 0.1, 0.05]
[[objects]]
shape = "box"
min = [26, 0]
max = [28, 40]
[[objects]]
shape = "disk"
center = [20.5, 6.0]
radius = 4.5
material = "glass"
[[objects]]
shape = "box"
min = [10, 30]
max = [14, 34]
[[lights]]
position = [2.5, 20.5]
[[lights]]
position = [3.5, 8.0]
color = [1.0, 0.5, 0.2]
[render]
frames = 6
[[animation]]
object = 1
keyframes = [{ frame = 0, offset = [0, 0] }, { frame = 5, offset = [-3, 25] }]
[[animation]]
object = 2
keyframes = [{ frame = 2, offset = [0, 0] }, { frame = 4, offset = [4, -6] }]
"""

SCENE_3D = """
[grid]
shape = [14, 16, 18]
[[objects]]
shape = "box"
min = [0, 0, 0]
max = [2, 16, 18]
[[objects]]
shape = "sphere"
center = [5.0, 5.0, 5.0]
radius = 3.0
material = [0.4, 0.8, 0.8]
[[lights]]
position = [12.5, 8.5, 9.5]
[render]
method = "exact"
[[animation]]
object = 1
keyframes = [{ frame = 0, offset = [0, 0, 0] }, { frame = 3, offset = [0, 6, 7] }]
"""


@pytest.mark.parametrize("method", ["bresenham", "exact"])
def test_frames_equal_full_propagations(tmp_path, method):
    scene = loads_scene(SCENE_2D)
    lines = []
    records = animate(scene, tmp_path / "out", method=method, device=DEVICE, progress=lines.append)
    assert [r["frame"] for r in records] == list(range(6))
    assert records[0]["full"] and records[0]["reason"] == "first"
    assert not any(r["full"] for r in records[1:])
    assert all(r["work"] < records[0]["work"] for r in records[1:])
    assert records[3]["work_ratio"] == records[3]["work"] / records[0]["work"]
    assert len(lines) == 6 and lines[1].startswith("frame    1: incremental")
    for r in records:
        exr = Path(r["exr"])
        assert exr == tmp_path / "out" / f"rolling_{r['frame']:04d}.exr" and exr.is_file()
        full = wm.propagate(animation.scene_at_frame(scene, r["frame"]), method, device=DEVICE)
        data = read_exr(exr)
        np.testing.assert_allclose(data.shading, full.shading, atol=1e-5, rtol=0)
        np.testing.assert_allclose(data.per_light, full.per_light, atol=1e-5, rtol=0)
    gif = tmp_path / "out" / "rolling.gif"
    with Image.open(gif) as image:
        assert image.size == (40 * 13, 32 * 13)  # enlarged to at least 512 pixels
        assert image.n_frames >= 2


def test_3d_png_previews_and_a_frame_count(tmp_path):
    path = tmp_path / "ball.toml"
    path.write_text(SCENE_3D)
    records = animate(path, tmp_path / "out", device=DEVICE, frames=3, write_exr=False, preview="png", view="slice")
    assert len(records) == 3 and all(r["exr"] is None for r in records)
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [f"ball_{k:04d}.png" for k in range(3)]
    with Image.open(tmp_path / "out" / "ball_0001.png") as image:
        assert image.size == (18 * 29, 16 * 29)  # middle z-slice (ny, nx), enlarged to >= 512
    assert records[1]["cells"] > 0 and records[1]["rays"] == 0  # exact mode from the file


def test_3d_previews_through_the_camera(tmp_path):
    path = tmp_path / "ball.toml"
    path.write_text(SCENE_3D)
    animate(path, tmp_path / "out", device=DEVICE, frames=2, write_exr=False, preview="gif")
    with Image.open(tmp_path / "out" / "ball.gif") as image:
        assert image.size == (512, 512)  # the default 512x512 view
        assert image.n_frames == 2  # the moving ball changes the view
    with pytest.raises(ValueError, match="view"):
        animate(path, tmp_path / "bad", device=DEVICE, view="top")
    assert not (tmp_path / "bad").exists()


def test_chosen_frames_and_no_outputs(tmp_path):
    scene = loads_scene(SCENE_2D)
    records = animate(scene, tmp_path / "o", device=DEVICE, frames=[5, 0, 5], write_exr=False, preview=None)
    assert [r["frame"] for r in records] == [5, 0, 5]
    assert records[0]["full"] and not records[1]["full"] and not records[2]["full"]
    assert records[2]["work"] > 0 and records[2]["changed_cells"] == records[1]["changed_cells"]
    assert list((tmp_path / "o").iterdir()) == []


def test_bad_arguments_write_nothing(tmp_path):
    scene = loads_scene(SCENE_2D)
    out = tmp_path / "nothing"
    with pytest.raises(ValueError, match="frames"):
        animate(scene, out, device=DEVICE, frames=7)
    with pytest.raises(ValueError, match="preview"):
        animate(scene, out, device=DEVICE, preview="mp4")
    with pytest.raises(ValueError, match="method"):
        animate(scene, out, method="nope", device=DEVICE)
    with pytest.raises(TypeError, match="progress"):
        animate(scene, out, device=DEVICE, progress="yes")
    assert not out.exists()


def test_failure_removes_what_was_written(tmp_path, monkeypatch):
    import warp_mas.io.preview as preview

    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(preview, "write_gif", broken)
    out = tmp_path / "out"
    with pytest.raises(OSError, match="disk full"):
        animate(loads_scene(SCENE_2D), out, device=DEVICE, frames=2)
    assert not out.exists()


def test_format_frame():
    line = format_frame({"frame": 3, "full": False, "reason": None, "work": 1234, "work_ratio": 0.05,
                         "changed_cells": 17, "seconds": 0.0123, "exr": "out/a_0003.exr"})
    assert line == ("frame    3: incremental        work        1,234 (  5.0% of full), 17 cells changed, 0.012 s"
                    " -> out/a_0003.exr")


def test_a_failed_animation_keeps_earlier_frames(tmp_path, monkeypatch):
    import warp_mas.io.preview as preview

    scene = loads_scene(SCENE_2D)
    out = tmp_path / "o"
    animate(scene, out, device=DEVICE, frames=2)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert len(before) == 3

    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(preview, "write_gif", broken)
    with pytest.raises(OSError, match="disk full"):
        animate(scene, out, device=DEVICE, frames=3)  # frames 0-2 written to temporaries, then the GIF fails
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_animate_refuses_to_write_over_an_input(tmp_path):
    scene = loads_scene(SCENE_2D)
    (tmp_path / "rolling.gif").write_bytes(b"my input")
    with pytest.raises(ValueError, match="inputs"):
        animate(scene, tmp_path, device=DEVICE, frames=1, inputs=[tmp_path / "rolling.gif"])
    assert (tmp_path / "rolling.gif").read_bytes() == b"my input"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rolling.gif"]


def test_animate_checks_fps_and_exposure_before_the_first_frame(tmp_path):
    scene = loads_scene(SCENE_2D)
    with pytest.raises(ValueError, match="fps"):
        animate(scene, tmp_path / "a", device=DEVICE, fps=0)
    with pytest.raises(ValueError, match="exposure"):
        animate(scene, tmp_path / "a", device=DEVICE, exposure=1e308)
    assert not (tmp_path / "a").exists()


def test_a_gif_too_large_for_the_memory_is_refused_before_the_first_frame(tmp_path, monkeypatch):
    import warp_mas.memory as memory

    monkeypatch.setattr(memory, "_host_available", lambda: 2**50)
    monkeypatch.setenv("WARP_MAS_MEMORY_LIMIT", "1M")  # a 512x512 preview is 0.75 MiB a frame
    scene = loads_scene(SCENE_2D)
    with pytest.raises(memory.InsufficientMemoryError, match="GIF preview of 2 frames.*preview='png'"):
        animate(scene, tmp_path / "a", device=DEVICE, frames=2)
    assert not (tmp_path / "a").exists()
    records = animate(scene, tmp_path / "a", device=DEVICE, frames=2, preview="png")
    assert len(records) == 2
