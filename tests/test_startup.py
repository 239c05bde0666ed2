"""Start-up: light imports, ``python -m warp_mas``, Warp's CUDA driver notice, the compile
announcement, progress output and the ``py.typed`` marker."""

import io
import itertools
import os
import subprocess
import sys
from pathlib import Path

import pytest

import warp_mas
from warp_mas.cli import Progress, main
from warp_mas.quiet import DRIVER_NOTICE, drop_lines, filtered_stderr, wants_cuda

from devices import DEVICE, GPUS

ROOT = Path(__file__).resolve().parent.parent
SCENES = ROOT / "scenes"
#: Modules that take a noticeable time to import; none of them belongs in a bare start-up.
HEAVY = ("warp", "OpenEXR", "PIL", "tqdm", "matplotlib", "torch", "warp_mas.propagate", "warp_mas.blackboard")


def run_python(code: str, env=None, cwd=ROOT) -> subprocess.CompletedProcess:
    env = dict(os.environ if env is None else env, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=cwd,
                          timeout=300)


def heavy_after(statement: str) -> list[str]:
    code = (f"import sys\n{statement}\n"
            f"print(sorted(m for m in {HEAVY!r} if m in sys.modules))")
    done = run_python(code)
    assert done.returncode == 0, done.stderr
    return eval(done.stdout.strip().splitlines()[-1])


def test_import_is_light():
    assert heavy_after("import warp_mas\nwarp_mas.Scene, warp_mas.PointLight") == []


@pytest.mark.parametrize("flag", ["--help", "--version"])
def test_help_and_version_are_light(flag):
    statement = f"from warp_mas.cli import main\ntry:\n    main([{flag!r}])\nexcept SystemExit:\n    pass"
    assert heavy_after(statement) == []


def test_a_bad_argument_is_reported_without_starting_warp(tmp_path):
    statement = (f"from warp_mas.cli import main\n"
                 f"assert main(['render', {str(tmp_path / 'missing.toml')!r}, '-o', {str(tmp_path)!r}]) == 2")
    assert heavy_after(statement) == []


def test_lazy_names_resolve_to_the_public_objects():
    done = run_python("import warp_mas as wm, warp_mas.incremental, warp_mas.propagate as p\n"
                      "from warp_mas.propagate import resolve_settings\n"
                      "print(callable(wm.propagate), callable(p), wm.propagate.__module__, wm.Result.__name__)")
    assert done.returncode == 0, done.stderr
    # importing the submodule warp_mas.propagate must not replace the function of that name
    assert done.stdout.split() == ["True", "True", "warp_mas.propagate", "Result"]
    assert set(warp_mas.__all__) <= set(dir(warp_mas))


def test_python_dash_m():
    done = subprocess.run([sys.executable, "-m", "warp_mas", "--version"], capture_output=True, text=True,
                          env=dict(os.environ, PYTHONPATH=str(ROOT)), timeout=60)
    assert done.returncode == 0 and done.stdout.strip() == f"warp-mas {warp_mas.__version__}"
    done = subprocess.run([sys.executable, "-m", "warp_mas", "render"], capture_output=True, text=True,
                          env=dict(os.environ, PYTHONPATH=str(ROOT)), timeout=60)
    assert done.returncode == 2 and "usage: warp-mas" in done.stderr


# -- Warp's CUDA driver notice -------------------------------------------------------------------


def test_filtered_stderr_drops_only_the_notice(capfd):
    with filtered_stderr(DRIVER_NOTICE):
        os.write(2, f"Warp CUDA warning: {DRIVER_NOTICE}. GPU execution will not be available.\n".encode())
        os.write(2, b"a real error from C\n")
        print("a real error from Python", file=sys.stderr)
    err = capfd.readouterr().err
    assert DRIVER_NOTICE not in err
    assert "a real error from C\n" in err and "a real error from Python\n" in err


def test_drop_lines_and_wants_cuda():
    assert drop_lines("keep\nnotice here\nkeep too", "notice") == "keep\nkeep too"
    assert [wants_cuda(d) for d in (None, "cpu", "cuda", "cuda:1", " CUDA:0")] == [False, False, True, True, True]


@pytest.mark.skipif(bool(GPUS), reason="a CUDA device is present: no notice to show")
def test_asking_for_cuda_keeps_the_notice(tmp_path):
    done = subprocess.run([sys.executable, "-m", "warp_mas", "render", str(SCENES / "paper_fig08_rays16.toml"),
                           "-o", str(tmp_path), "--device", "cuda:0"], capture_output=True, text=True,
                          env=dict(os.environ, PYTHONPATH=str(ROOT)), timeout=300)
    assert done.returncode == 2
    assert DRIVER_NOTICE in done.stderr and "warp-mas: error:" in done.stderr


def test_default_device_runs_are_quiet(tmp_path):
    """The README's first command names no --device: on a CPU-only machine neither the CLI nor
    the library (whose memory check asks Warp about the default device before propagating)
    prints the CUDA driver notice, and the CLI prints no Warp banner."""
    import warp as wp

    if wp.is_cuda_available():
        pytest.skip("a CUDA device is present: the default device is a GPU")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    cli = subprocess.run([sys.executable, "-m", "warp_mas", "render", str(SCENES / "paper_fig08_rays16.toml"),
                          "-o", str(tmp_path / "out")], capture_output=True, text=True, env=env, timeout=600)
    assert cli.returncode == 0, cli.stderr
    assert DRIVER_NOTICE not in cli.stdout + cli.stderr and "Warp 1." not in cli.stdout + cli.stderr
    script = ("import numpy as np, warp_mas as wm\n"
              "s = wm.Scene(np.zeros((8, 8, 3), np.float32), [wm.PointLight((1.5, 1.5))])\n"
              "print(wm.propagate(s).shading.max())\n")
    lib = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=600)
    assert lib.returncode == 0, lib.stderr
    assert DRIVER_NOTICE not in lib.stdout + lib.stderr


# -- compiling -----------------------------------------------------------------------------------


def test_first_run_announces_compilation(tmp_path):
    """A fresh kernel cache: the first run says it compiles, the second does not; neither
    prints Warp's CUDA driver notice or banner."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), WARP_CACHE_PATH=str(tmp_path / "cache"))
    command = [sys.executable, "-m", "warp_mas", "render", str(SCENES / "paper_fig08_rays16.toml"),
               "-o", str(tmp_path / "out"), "--device", DEVICE]
    first = subprocess.run(command, capture_output=True, text=True, env=env, timeout=600)
    second = subprocess.run(command, capture_output=True, text=True, env=env, timeout=600)
    assert first.returncode == 0 and second.returncode == 0, first.stderr + second.stderr
    lines = first.stdout.splitlines()
    assert "compiling Warp kernels (first run only)" in lines
    # announced before the propagation it precedes, and timed apart from it
    assert lines.index("compiling Warp kernels (first run only)") < next(
        k for k, line in enumerate(lines) if line.startswith("propagated "))
    assert any(line.startswith("compiled Warp kernels in ") for line in lines)
    assert "compil" not in second.stdout
    for run in (first, second):  # on a CPU-only machine: no CUDA driver notice, no Warp banner
        assert DRIVER_NOTICE not in run.stdout + run.stderr and "Warp 1." not in run.stdout


@pytest.mark.parametrize("tasks, launch", [
    (("bresenham",), "wm.propagate(scene, 'bresenham', device=DEVICE)"),
    (("exact",), "wm.propagate(scene, 'exact', device=DEVICE)"),
    (("exact",), "wm.propagate(scene, 'exact', device=DEVICE, per_light=False)"),
    (("bresenham", "incremental"), "p = wm.Propagator(scene, 'bresenham', device=DEVICE); p.run(); "
                                    "p.update(absorption=scene.absorption[::-1].copy()); p.run()"),
    (("exact", "incremental"), "p = wm.Propagator(scene, 'exact', device=DEVICE); p.run(); "
                                "p.update(absorption=scene.absorption[::-1].copy()); p.run()"),
    (("bresenham", "view"), "wm.render_view(scene, wm.propagate(scene, device=DEVICE), wm.Camera((6, -20, 6), (6, 6, 6), size=(8, 8)), "
                              "device=DEVICE)"),
])
def test_load_kernels_covers_every_module_a_task_launches(tasks, launch):
    """After ``load_kernels(modules_for(...))`` the task loads no further Warp module, so no
    compilation can fall inside the time it reports."""
    code = f"""
import warp as wp, warp_mas as wm
from warp_mas.quiet import quiet_warp
from warp_mas.kernel_cache import load_kernels, modules_for
quiet_warp()
DEVICE = {DEVICE!r}
import numpy as np
grid = np.zeros((12, 12, 12, 3), np.float32)
grid[:2] = 1.0
grid[4:7, 4:7, 4:7] = 0.4
scene = wm.Scene(grid, [wm.PointLight((10.5, 6.0, 6.0)), wm.PointLight((10.5, 3.0, 8.0))])
load_kernels(modules_for(*{tasks!r}), DEVICE)
def loaded():
    return {{m.name for m in wp._src.context.user_modules.values() if m.execs}}
before = loaded()
{launch}
print(sorted(loaded() - before))
"""
    done = run_python(code)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().splitlines()[-1] == "[]"


# -- progress ------------------------------------------------------------------------------------


class Terminal(io.StringIO):
    def isatty(self):
        return True


def test_progress_plain_lines_in_a_log(monkeypatch):
    clock = itertools.count(0.0, 1.0)  # a second per call
    monkeypatch.setattr("warp_mas.cli.time.perf_counter", lambda: next(clock))
    stream = io.StringIO()
    progress = Progress("propagating", stream=stream)
    for done in range(0, 101, 5):
        progress(done, 100)
    lines = stream.getvalue().splitlines()
    assert [line.split(":")[1].split("%")[0].strip() for line in lines] == [str(p) for p in range(0, 101, 10)]
    assert "s left)" in lines[-1] and "\r" not in stream.getvalue()


def test_progress_bar_on_a_terminal(monkeypatch):
    clock = itertools.count(0.0, 1.0)
    monkeypatch.setattr("warp_mas.cli.time.perf_counter", lambda: next(clock))
    monkeypatch.setattr(Progress, "BAR_OPTIONS", dict(Progress.BAR_OPTIONS, mininterval=0))
    stream = Terminal()
    progress = Progress("propagating", unit="ray", stream=stream)
    for done in range(0, 1001, 100):
        progress(done, 1000)
    text = stream.getvalue()
    assert "\r" in text and "propagating" in text and "900/1.00k" in text and "ray/s" in text
    assert "%)" not in text  # no plain lines on a terminal
    assert progress.bar is None  # closed at the end


def test_no_bar_for_a_quick_run():
    stream = Terminal()
    progress = Progress("propagating", stream=stream)
    for done in range(0, 101, 10):
        progress(done, 100)
    assert stream.getvalue() == "" and progress.bar is None


def test_view_prints_a_header(tmp_path, capsys):
    assert main(["view", str(SCENES / "room3d_bulbs.toml"), "-o", str(tmp_path), "--device", DEVICE]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert first.startswith("room3d_bulbs: 64x96x96 grid, 3 light(s), method=bresenham, combine=mean")
    assert "view" in first


# -- packaging -----------------------------------------------------------------------------------


def test_py_typed_is_shipped():
    setuptools_config = pytest.importorskip("setuptools.config.pyprojecttoml")
    config = setuptools_config.read_configuration(ROOT / "pyproject.toml")
    assert (ROOT / "warp_mas" / "py.typed").is_file()
    assert "py.typed" in config["tool"]["setuptools"]["package-data"]["warp_mas"]
    assert any(d.startswith("tqdm") for d in config["project"]["dependencies"])
