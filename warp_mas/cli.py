"""The ``warp-mas`` command line.

    warp-mas render  SCENE.toml -o OUTDIR   # OUTDIR/<stem>.exr and a tone-mapped <stem>.png
    warp-mas compare SCENE.toml -o OUTDIR   # shadow mapping | shadow volumes | ray casting
    warp-mas animate SCENE.toml -o OUTDIR   # one EXR per frame, a preview GIF, incremental
    warp-mas view    SCENE.toml -o OUTDIR   # a camera view of a 3D scene: <stem>_view.png/.exr

Errors are one line on stderr and exit status 2 (MemoryError included). Every output is
reserved before any work (an output folder below a file, or an output that is one of the run's
inputs, is refused) and written to a temporary file that is renamed into place only when all
of them are complete: a failed or interrupted run leaves every earlier file exactly as it was
and removes only the temporary files it created. Ctrl-C exits with status 130, SIGTERM with
143. Warp, OpenEXR and Pillow are imported only once the arguments are known to be good.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import threading
import time
from pathlib import Path

EXIT_ERROR = 2
#: Exit statuses after SIGINT (Ctrl-C) and SIGTERM: 128 + the signal number, as shells report.
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143


class CommandError(Exception):
    """A problem to report in one line, without a traceback."""


def _say(message: str):
    print(message, flush=True)


class Progress:
    """Prints ``label: NN%`` to stderr in steps of 10%, once a run has lasted a second."""

    def __init__(self, label: str):
        self.label = label
        self.start = time.perf_counter()
        self.last = -1

    def __call__(self, done: int, total: int):
        percent = int(100 * done / max(total, 1))
        if time.perf_counter() - self.start < 1.0 or percent // 10 == self.last // 10:
            return
        self.last = percent
        print(f"  {self.label}: {percent:3d}%", file=sys.stderr, flush=True)


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread so that every cleanup runs as for Ctrl-C."""


def _raise_terminated(signum, frame):
    raise Terminated()


def _outputs(args, scene, names: list[str]):
    """Reserve every output of the command now (before any work): ``(Outputs, temp paths)``.

    Refuses a folder below a file, an unwritable folder and an output that is one of the
    command's inputs; a failed or interrupted command leaves earlier files as they were.
    """
    from .io.outputs import Outputs, input_paths

    outputs = Outputs(args.outdir, inputs=input_paths(scene, args.scene), argument="-o/--outdir")
    try:
        return outputs, [outputs.path(name) for name in names]
    except BaseException:
        outputs.rollback()
        raise


def _check_outdir(outdir: str) -> Path:
    from .io.outputs import check_folder

    return check_folder(outdir, "-o/--outdir")


def _check_device(name):
    """The Warp device named by --device, or a one-line error listing the devices there are."""
    if name is None:
        return None
    import warp as wp

    try:
        return str(wp.get_device(name))
    except Exception:
        available = ", ".join(str(d) for d in wp.get_devices())
        raise CommandError(f"--device {name!r} is not available on this machine; devices: {available}") from None


def _check_memory(scene, device, command: str) -> None:
    """The propagation's memory, estimated before any work (every light's layer is kept)."""
    from .propagate import check_memory

    check_memory(scene, True, device, caller=f"warp-mas {command}")


def _load(args):
    from .scenefile import load_scene

    return load_scene(args.scene)


def _settings(args, scene):
    from .propagate import resolve_settings

    return resolve_settings(scene, args.method, args.combine, args.samples)


def _preview_2d(shading, exposure: float):
    """A tone-mapped image of a 2D shading, enlarged so that small grids can be seen."""
    from .display import tonemap, upscale_nearest

    image = tonemap(shading, exposure=exposure)
    factor = max(1, 512 // max(image.shape[:2]))
    return upscale_nearest(image, factor) if factor > 1 else image


def _preview(result, exposure: float):
    if result.ndim == 2:
        return _preview_2d(result.shading, exposure)
    from .display import slice_grid, tonemap

    return tonemap(slice_grid(result.shading, axis=0, count=9), exposure=exposure)


def cmd_render(args) -> None:
    scene = _load(args)
    method, combine, samples = _settings(args, scene)
    device = _check_device(args.device)
    _check_memory(scene, device, "render")
    stem = Path(args.scene).stem
    outputs, (exr_temp, png_temp) = _outputs(args, scene, [f"{stem}.exr", f"{stem}.png"])
    with outputs:
        n_rays = "every cell" if method == "exact" else "the boundary cells"
        _say(f"{scene.name}: {'x'.join(map(str, scene.shape))} grid, {len(scene.lights)} light(s), "
             f"method={method}, combine={combine}" + (f", samples={samples}" if method == "exact" else ""))
        from .io.exr import write_exr
        from .io.preview import write_png
        from .propagate import propagate

        start = time.perf_counter()
        result = propagate(scene, method, combine, samples=samples, device=device,
                           progress=Progress(f"propagating toward {n_rays}"))
        seconds = time.perf_counter() - start
        _say(f"propagated {result.stats['work']:,} ray steps in {seconds:.3f} s on {result.stats['device']}")
        write_exr(exr_temp, result)
        write_png(png_temp, _preview(result, args.exposure))
    exr, png = outputs.final(exr_temp), outputs.final(png_temp)
    _say(f"wrote {exr} (linear HDR shading, {len(scene.lights)} per-light layer(s))")
    _say(f"wrote {png} (tone-mapped preview)")
    _say(f"done in {time.perf_counter() - start:.3f} s")


def cmd_compare(args) -> None:
    scene = _load(args)
    if scene.ndim != 2:
        raise CommandError(f"compare needs a 2D scene; {args.scene} is {scene.ndim}D with shape {scene.shape}")
    method, combine, samples = _settings(args, scene)
    if args.resolution < 1:
        raise CommandError(f"--resolution must be >= 1, got {args.resolution}")
    device = _check_device(args.device)
    _check_memory(scene, device, "compare")
    stem = Path(args.scene).stem
    outputs, (png_temp,) = _outputs(args, scene, [f"{stem}_compare.png"])
    with outputs:
        from .classic import shadow_map, shadow_volume
        from .display import side_by_side
        from .io.preview import write_png
        from .propagate import propagate

        start = time.perf_counter()
        panels = {}
        t0 = time.perf_counter()
        panels[f"shadow mapping ({args.resolution} bins)"] = shadow_map(scene, resolution=args.resolution,
                                                                         combine=combine).shading
        t1 = time.perf_counter()
        panels["shadow volumes"] = shadow_volume(scene, combine=combine).shading
        t2 = time.perf_counter()
        panels[f"light ray-casting ({method})"] = propagate(scene, method, combine, samples=samples,
                                                            device=device).shading
        t3 = time.perf_counter()
        _say(f"{scene.name}: shadow mapping {t1 - t0:.3f} s, shadow volumes {t2 - t1:.3f} s, "
             f"ray casting {t3 - t2:.3f} s")
        images = [_preview_2d(shading, args.exposure) for shading in panels.values()]
        write_png(png_temp, side_by_side(images, labels=list(panels)))
    _say(f"wrote {outputs.final(png_temp)} ({', '.join(panels)})")
    _say(f"done in {time.perf_counter() - start:.3f} s")


def cmd_animate(args) -> None:
    scene = _load(args)
    method, combine, samples = _settings(args, scene)
    if not scene.animation:
        raise CommandError(f"{args.scene} has no [[animation]] keyframes to animate")
    outdir = _check_outdir(args.outdir)
    device = _check_device(args.device)
    from .animate import animate

    start = time.perf_counter()
    rows = animate(scene, outdir, method=method, combine=combine, samples=samples, device=device,
                   frames=args.frames, progress=_say, exposure=args.exposure, inputs=[args.scene])
    _say(f"wrote {len(rows)} frame(s) to {outdir} in {time.perf_counter() - start:.3f} s")


def cmd_view(args) -> None:
    scene = _load(args)
    if scene.ndim != 3:
        raise CommandError(f"view needs a 3D scene; {args.scene} is {scene.ndim}D with shape {scene.shape}")
    method, combine, samples = _settings(args, scene)
    device = _check_device(args.device)
    from .render import Camera, render_view
    from .render.view import check_view_memory

    camera = Camera.from_scene(scene)
    check_view_memory(camera, device)  # before propagating, not after
    _check_memory(scene, device, "view")
    stem = Path(args.scene).stem
    outputs, (exr_temp, png_temp) = _outputs(args, scene, [f"{stem}_view.exr", f"{stem}_view.png"])
    with outputs:
        from .display import tonemap
        from .io.exr import write_image_exr
        from .io.preview import write_png
        from .propagate import propagate

        start = time.perf_counter()
        result = propagate(scene, method, combine, samples=samples, device=device,
                           progress=Progress("propagating"))
        t1 = time.perf_counter()
        image = render_view(scene, result, camera, device=device)
        t2 = time.perf_counter()
        _say(f"{scene.name}: propagated in {t1 - start:.3f} s ({method}), rendered {image.shape[1]}x{image.shape[0]} "
             f"view in {t2 - t1:.3f} s")
        write_image_exr(exr_temp, image)
        write_png(png_temp, tonemap(image, exposure=args.exposure))
    _say(f"wrote {outputs.final(exr_temp)} (HDR view)")
    _say(f"wrote {outputs.final(png_temp)} (tone-mapped)")


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text!r}")
    return value


def _exposure(text: str) -> float:
    from .display import _MAX_EXPOSURE

    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number of stops, got {text!r}") from None
    if not math.isfinite(value) or abs(value) > _MAX_EXPOSURE:
        raise argparse.ArgumentTypeError(f"must be a finite number of stops in [-{_MAX_EXPOSURE:g}, "
                                         f"{_MAX_EXPOSURE:g}], got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    parser = argparse.ArgumentParser(prog="warp-mas", description="Light propagation through absorption grids.")
    parser.add_argument("--version", action="version", version=f"warp-mas {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    def common(p):
        p.add_argument("scene", help="a TOML scene file (see scenes/)")
        p.add_argument("-o", "--outdir", required=True, help="folder for the outputs (created if missing)")
        p.add_argument("--method", choices=["bresenham", "exact"], help="default: the scene's [render] method")
        p.add_argument("--combine", choices=["mean", "sum"], help="default: the scene's [render] combine")
        p.add_argument("--samples", type=_positive_int, help="sub-cell samples for --method exact")
        p.add_argument("--device", default=None, help="Warp device, e.g. cpu or cuda:0 (default: Warp's default)")
        p.add_argument("--exposure", type=_exposure, default=0.0, help="preview exposure in stops")

    p = sub.add_parser("render", help="propagate a scene; write EXR and a PNG preview")
    common(p)
    p.set_defaults(func=cmd_render)
    p = sub.add_parser("compare", help="shadow mapping, shadow volumes and ray casting side by side (2D)")
    common(p)
    p.add_argument("--resolution", type=int, default=256, help="shadow map bins around each light")
    p.set_defaults(func=cmd_compare)
    p = sub.add_parser("animate", help="render the scene's keyframed animation incrementally")
    common(p)
    p.add_argument("--frames", type=_positive_int, default=None, help="number of frames (default: the scene's)")
    p.set_defaults(func=cmd_animate)
    p = sub.add_parser("view", help="render a 3D scene from its [camera]")
    common(p)
    p.set_defaults(func=cmd_view)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        from .quiet import quiet_warp

        quiet_warp()
        if not Path(args.scene).exists():
            raise CommandError(f"scene file {args.scene!r} does not exist")
        if not Path(args.scene).is_file():
            raise CommandError(f"scene file {args.scene!r} is not a file")
        args.func(args)
    except (CommandError, ValueError, TypeError, OSError) as exc:
        print(f"warp-mas: error: {exc}", file=sys.stderr)
        return EXIT_ERROR
    except MemoryError as exc:
        print(f"warp-mas: error: out of memory ({exc or 'no details'}); try a smaller grid, fewer lights "
              f"or a smaller image", file=sys.stderr)
        return EXIT_ERROR
    except Terminated:
        print("warp-mas: terminated", file=sys.stderr)
        return EXIT_TERMINATED
    except KeyboardInterrupt:
        print("warp-mas: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    return 0


if __name__ == "__main__":
    sys.exit(main())
