"""The command line: every paper scene renders; errors are one line, exit 2, no files left."""

import importlib
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from warp_mas.cli import main
from warp_mas.io import read_exr

from devices import DEVICE

SCENES = Path(__file__).resolve().parent.parent / "scenes"
PAPER_SCENES = sorted(SCENES.glob("paper_fig*.toml"))


def test_paper_scenes_are_bundled():
    names = {p.name.split("_")[1] for p in PAPER_SCENES}
    assert {"fig08", "fig12", "fig13", "fig14", "fig16", "fig17"} <= names
    assert len([p for p in PAPER_SCENES if p.name.startswith("paper_fig18")]) >= 4


@pytest.mark.parametrize("scene", PAPER_SCENES, ids=lambda p: p.stem)
def test_render_every_paper_scene(scene, tmp_path, capsys):
    assert main(["render", str(scene), "-o", str(tmp_path), "--device", DEVICE]) == 0
    out = capsys.readouterr().out
    exr, png = tmp_path / f"{scene.stem}.exr", tmp_path / f"{scene.stem}.png"
    assert exr.is_file() and png.is_file()
    assert str(exr) in out and "ray steps" in out and "done in" in out
    data = read_exr(exr)
    assert data.shading.dtype == np.float32 and np.isfinite(data.shading).all()
    assert data.shading.max() > 0, "a paper scene rendered black"
    assert data.metadata["method"] in ("bresenham", "exact")


@pytest.mark.parametrize("scene", ["paper_fig12_opaque.toml", "paper_fig13_semiopaque.toml"])
def test_compare(scene, tmp_path):
    from PIL import Image

    assert main(["compare", str(SCENES / scene), "-o", str(tmp_path), "--device", DEVICE]) == 0
    image = Image.open(tmp_path / scene.replace(".toml", "_compare.png"))
    assert image.width > 2 * image.height  # three panels side by side


def test_exact_method_from_the_command_line(tmp_path):
    assert main(["render", str(SCENES / "paper_fig08_rays16.toml"), "-o", str(tmp_path), "--method", "exact",
                 "--samples", "4", "--device", DEVICE]) == 0
    assert read_exr(tmp_path / "paper_fig08_rays16.exr").metadata["samples"] == 4


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "warp_mas.cli", *args], capture_output=True, text=True, timeout=120)


def test_bad_scene_is_one_line_no_traceback_no_files(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[grid]\nshape = [8, 8]\n[[lights]]\nposition = [20.0, 1.0]\n')
    out = tmp_path / "out"
    proc = run_cli("render", str(bad), "-o", str(out))
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    lines = [l for l in proc.stderr.splitlines() if l.startswith("warp-mas")]
    assert len(lines) == 1 and "bad.toml" in lines[0] and "lights[0]" in lines[0]
    assert not out.exists()


def test_missing_scene_and_bad_options(tmp_path, capsys):
    assert main(["render", str(tmp_path / "nope.toml"), "-o", str(tmp_path / "o")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["render", str(SCENES / "paper_fig08_rays16.toml"), "-o", str(tmp_path / "o"),
                 "--samples", "3"]) == 2  # samples with bresenham
    assert "samples" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
    a_file = tmp_path / "file"
    a_file.write_text("x")
    assert main(["render", str(SCENES / "paper_fig08_rays16.toml"), "-o", str(a_file)]) == 2
    assert main(["compare", str(SCENES / "room3d_bulbs.toml"), "-o", str(tmp_path / "c")]) == 2
    assert "2D" in capsys.readouterr().err


def test_failure_while_writing_leaves_nothing(tmp_path, monkeypatch):
    import warp_mas.io.preview as preview

    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(preview, "write_png", broken)
    out = tmp_path / "out"
    assert main(["render", str(SCENES / "paper_fig08_rays16.toml"), "-o", str(out), "--device", DEVICE]) == 2
    assert not out.exists()


def test_animate_writes_frames_and_a_gif(tmp_path, capsys):
    from PIL import Image

    scene = SCENES / "anim_sliding_glass.toml"
    assert main(["animate", str(scene), "-o", str(tmp_path), "--device", DEVICE, "--frames", "4"]) == 0
    out = capsys.readouterr().out
    assert len(list(tmp_path.glob("anim_sliding_glass_*.exr"))) == 4
    gif = Image.open(tmp_path / "anim_sliding_glass.gif")
    assert gif.n_frames == 4
    lines = [l for l in out.splitlines() if l.startswith("frame")]
    assert len(lines) == 4 and "full" in lines[0] and "incremental" in lines[1] and "work" in lines[1]


def test_animate_needs_keyframes(tmp_path, capsys):
    assert main(["animate", str(SCENES / "paper_fig12_opaque.toml"), "-o", str(tmp_path / "a")]) == 2
    assert "animation" in capsys.readouterr().err
    assert not (tmp_path / "a").exists()


def test_view_renders_every_3d_scene(tmp_path):
    import numpy as np
    from PIL import Image

    for scene in sorted(SCENES.glob("*.toml")):
        from warp_mas import load_scene

        if load_scene(scene).ndim != 3:
            continue
        assert main(["view", str(scene), "-o", str(tmp_path), "--device", DEVICE]) == 0
        image = np.asarray(Image.open(tmp_path / f"{scene.stem}_view.png"))
        assert image.std() > 5, f"{scene.stem}: a blank view"
        assert (tmp_path / f"{scene.stem}_view.exr").is_file()


def test_preview_flags_change_the_picture(tmp_path, capsys):
    import numpy as np
    from PIL import Image

    scene = SCENES / "paper_fig13_semiopaque.toml"

    def png(*flags):
        out = tmp_path / "_".join(f.strip("-") for f in flags) if flags else tmp_path / "default"
        assert main(["render", str(scene), "-o", str(out), "--device", DEVICE, *flags]) == 0
        return np.asarray(Image.open(out / "paper_fig13_semiopaque.png").convert("RGB")).astype(int)

    default = png()
    assert default.shape == (512, 512, 3)
    block = default[2 * 112, 2 * 78]                      # inside the opaque block: drawn green
    assert block[1] > block[0] + 40
    bare = png("--no-objects")
    assert tuple(bare[2 * 112, 2 * 78]) == (0, 0, 0)      # the bare shading: an opaque cell is black
    lit = default[2 * 10, 2 * 10]
    assert 185 <= lit[0] <= 215 and lit[0] == lit[1] == lit[2]     # lit: the light "paper" white
    full = png("--exposure", "0")
    assert tuple(full[2 * 10, 2 * 10]) == (255, 255, 255)          # exposure 0 + clamp: lit = 1 = white
    tinted = full[2 * 200, 2 * 178]                                # in the glass's shadow: blue
    assert tinted[2] > tinted[0] + 60 and 90 < tinted[0] < 150      # red: about 0.94 ** 14 = 0.42
    assert png("--exposure", "0", "--gamma", "srgb")[2 * 200, 2 * 178, 0] > tinted[0] + 40  # lifted
    assert png("--curve", "aces", "--exposure", "0")[2 * 10, 2 * 10, 0] < 255
    capsys.readouterr()
    for flag, value in (("--gamma", "-1"), ("--exposure", "bright"), ("--curve", "filmic")):
        with pytest.raises(SystemExit) as exit_info:  # argparse: usage and status 2
            main(["render", str(scene), "-o", str(tmp_path / "bad"), flag, value])
        assert exit_info.value.code == 2 and flag in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()


def test_view_writes_the_camera_into_the_exr_header(tmp_path):
    import warp_mas as wm
    from warp_mas.render import Camera

    scene_path = SCENES / "soft3d_area.toml"
    assert main(["view", str(scene_path), "-o", str(tmp_path), "--device", DEVICE]) == 0
    header = wm.read_exr(tmp_path / "soft3d_area_view.exr").metadata
    camera = Camera.from_scene(wm.load_scene(scene_path))
    assert [float(v) for v in header["camera_position"].split()] == list(camera.position)
    assert [float(v) for v in header["camera_look_at"].split()] == list(camera.look_at)
    assert float(header["camera_fov_deg"]) == camera.fov_deg
    assert header["camera_size"] == "512 512"
    assert "exposure_stops" in header


def test_render_of_a_3d_scene_previews_its_camera_view(tmp_path):
    import numpy as np
    from PIL import Image

    scene = tmp_path / "cube.toml"
    scene.write_text('[grid]\nshape = [16, 16, 16]\n\n[[objects]]\nshape = "box"\nmin = [0, 0, 0]\n'
                     'max = [2, 16, 16]\n\n[[objects]]\nshape = "box"\nmin = [2, 6, 6]\nmax = [8, 10, 10]\n\n'
                     '[[lights]]\nposition = [14.5, 4.5, 4.5]\n\n[camera]\nposition = [30, -20, -10]\nsize = [96, 128]\n')
    assert main(["render", str(scene), "-o", str(tmp_path / "r"), "--device", DEVICE]) == 0
    png = np.asarray(Image.open(tmp_path / "r" / "cube.png").convert("RGB"))
    assert png.shape == (96, 128, 3) and png.std() > 20
    assert main(["view", str(scene), "-o", str(tmp_path / "v"), "--device", DEVICE]) == 0
    np.testing.assert_array_equal(png, np.asarray(Image.open(tmp_path / "v" / "cube_view.png").convert("RGB")))


# ----------------------------------------------------------------------------- hostile runs

OK_SCENE = '[grid]\nshape = [8, 8]\n[[lights]]\nposition = [1.5, 1.5]\n'
VIEW_SCENE = ('[grid]\nshape = [6, 6, 6]\n[[objects]]\nshape = "box"\nmin = [0, 0, 0]\nmax = [1, 6, 6]\n'
              '[[lights]]\nposition = [4.5, 3.5, 3.5]\n[camera]\nposition = [5.5, -8, 3]\nsize = [16, 16]\n')


def snapshot(folder: Path) -> dict:
    """Every file in a folder with its bytes (temporary files included, so leftovers show)."""
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())} if folder.exists() else {}


@pytest.fixture
def rendered(tmp_path):
    """``ok.toml`` rendered once into ``out/``: the earlier outputs a failing run must keep."""
    scene = tmp_path / "ok.toml"
    scene.write_text(OK_SCENE)
    out = tmp_path / "out"
    assert main(["render", str(scene), "-o", str(out), "--device", DEVICE]) == 0
    before = snapshot(out)
    assert set(before) == {"ok.exr", "ok.png"}
    return scene, out, before


def test_a_failed_render_keeps_the_earlier_outputs(rendered, monkeypatch, capsys):
    import warp_mas.io.preview as preview

    scene, out, before = rendered

    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(preview, "write_png", broken)  # fails after the EXR is complete
    assert main(["render", str(scene), "-o", str(out), "--device", DEVICE]) == 2
    assert "disk full" in capsys.readouterr().err
    assert snapshot(out) == before


def test_an_interrupt_while_writing_keeps_the_earlier_outputs(rendered, monkeypatch, capsys):
    import warp_mas.io.exr as exr

    scene, out, before = rendered
    real = exr.write_exr

    def interrupted(path, result, **kwargs):
        real(path, result, **kwargs)
        raise KeyboardInterrupt

    monkeypatch.setattr(exr, "write_exr", interrupted)
    assert main(["render", str(scene), "-o", str(out), "--device", DEVICE]) == 130
    assert snapshot(out) == before


@pytest.mark.parametrize("argv, flag", [(["--exposure", "nan"], "--exposure"), (["--exposure", "inf"], "--exposure"),
                                        (["--exposure", "1e308"], "--exposure"), (["--samples", "0"], "--samples"),
                                        (["--method", "exact", "--samples", "-3"], "--samples")])
def test_bad_flags_name_the_flag_and_change_nothing(rendered, argv, flag, capsys):
    scene, out, before = rendered
    with pytest.raises(SystemExit) as exit_:
        main(["render", str(scene), "-o", str(out), *argv])
    assert exit_.value.code == 2
    assert flag in capsys.readouterr().err
    assert snapshot(out) == before


def never(*args, **kwargs):
    raise AssertionError("propagated although the command could not succeed")


def test_outdir_below_a_file_is_refused_before_propagating(tmp_path, monkeypatch, capsys):
    propagate = importlib.import_module("warp_mas.propagate")  # the module, not the function of that name

    scene = tmp_path / "ok.toml"
    scene.write_text(OK_SCENE)
    monkeypatch.setattr(propagate, "propagate", never)
    assert main(["render", str(scene), "-o", str(scene / "out")]) == 2
    err = capsys.readouterr().err
    assert "-o/--outdir" in err and "is a file" in err and len(err.strip().splitlines()) == 1


def test_render_refuses_to_write_over_its_own_mask(tmp_path, monkeypatch, capsys):
    from PIL import Image

    propagate = importlib.import_module("warp_mas.propagate")  # the module, not the function of that name

    pixels = np.full((16, 16), 255, np.uint8)
    pixels[4:10, 4:10] = 0
    Image.fromarray(pixels).save(tmp_path / "logo.png")
    mask_bytes = (tmp_path / "logo.png").read_bytes()
    (tmp_path / "logo.toml").write_text('[grid]\nshape = [16, 16]\n[[objects]]\nshape = "mask"\npath = "logo.png"\n'
                                        '[[lights]]\nposition = [1.5, 1.5]\n')
    monkeypatch.setattr(propagate, "propagate", never)
    assert main(["render", str(tmp_path / "logo.toml"), "-o", str(tmp_path)]) == 2
    assert "inputs" in capsys.readouterr().err
    assert (tmp_path / "logo.png").read_bytes() == mask_bytes
    assert sorted(p.name for p in tmp_path.iterdir()) == ["logo.png", "logo.toml"]


def test_view_failure_keeps_the_earlier_view(tmp_path, monkeypatch):
    import warp_mas.io.preview as preview

    scene = tmp_path / "box.toml"
    scene.write_text(VIEW_SCENE)
    out = tmp_path / "out"
    assert main(["view", str(scene), "-o", str(out), "--device", DEVICE]) == 0
    before = snapshot(out)
    assert set(before) == {"box_view.exr", "box_view.png"}

    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(preview, "write_png", broken)
    assert main(["view", str(scene), "-o", str(out), "--device", DEVICE]) == 2
    assert snapshot(out) == before


def test_animate_failure_keeps_the_earlier_frames(tmp_path, monkeypatch):
    import warp_mas.io.preview as preview

    scene = SCENES / "anim_sliding_glass.toml"
    out = tmp_path / "out"
    assert main(["animate", str(scene), "-o", str(out), "--device", DEVICE, "--frames", "2"]) == 0
    before = snapshot(out)
    assert len(before) == 3

    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(preview, "write_gif", broken)  # after every frame's EXR is written
    assert main(["animate", str(scene), "-o", str(out), "--device", DEVICE, "--frames", "2"]) == 2
    assert snapshot(out) == before


def test_memory_errors_are_one_line(tmp_path, monkeypatch, capsys):
    propagate = importlib.import_module("warp_mas.propagate")  # the module, not the function of that name

    scene = tmp_path / "ok.toml"
    scene.write_text(OK_SCENE)

    def exhausted(*args, **kwargs):
        raise MemoryError("Unable to allocate 31.3 GiB")

    monkeypatch.setattr(propagate, "propagate", exhausted)
    assert main(["render", str(scene), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "out of memory" in err[0] and "31.3 GiB" in err[0]
    assert not (tmp_path / "out").exists()


def test_a_request_too_large_for_the_memory_is_refused_with_the_way_out(rendered, monkeypatch, capsys):
    scene, out, before = rendered
    monkeypatch.setenv("WARP_MAS_MEMORY_LIMIT", "4K")
    assert main(["render", str(scene), "-o", str(out), "--device", DEVICE]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "warp-mas render" in err[0] and "needs about" in err[0] and "fewer lights or a smaller grid" in err[0]
    assert snapshot(out) == before


def test_unavailable_device_lists_the_devices(tmp_path, capsys):
    import warp as wp

    if wp.is_cuda_available():
        pytest.skip("a CUDA device is present")
    scene = tmp_path / "ok.toml"
    scene.write_text(OK_SCENE)
    assert main(["render", str(scene), "-o", str(tmp_path / "out"), "--device", "cuda:0"]) == 2
    err = capsys.readouterr().err
    assert "--device 'cuda:0'" in err and "devices: cpu" in err
    assert not (tmp_path / "out").exists()


SIGTERM_DURING = """
import importlib, os, signal, sys
p = importlib.import_module("warp_mas.propagate")

def terminated(*args, **kwargs):
    os.kill(os.getpid(), signal.SIGTERM)
    for _ in range(10**8):  # the handler runs at the next bytecode
        pass
    raise AssertionError("SIGTERM was not delivered")

p.propagate = terminated
from warp_mas.cli import main
sys.exit(main(sys.argv[1:]))
"""


def test_sigterm_cleans_up_and_exits_143(rendered):
    scene, out, before = rendered
    proc = subprocess.run([sys.executable, "-c", SIGTERM_DURING, "render", str(scene), "-o", str(out)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 143, proc.stderr
    assert "terminated" in proc.stderr and "Traceback" not in proc.stderr
    assert snapshot(out) == before  # no temporary file left, the earlier outputs as they were
