"""The ``warp-mas`` command line.

    warp-mas render  SCENE.toml -o OUTDIR   # OUTDIR/<stem>.exr and a tone-mapped <stem>.png
    warp-mas compare SCENE.toml -o OUTDIR   # shadow mapping | shadow volumes | ray casting
    warp-mas animate SCENE.toml -o OUTDIR   # one EXR per frame, a preview GIF, incremental
    warp-mas view    SCENE.toml -o OUTDIR   # a camera view of a 3D scene: <stem>_view.png/.exr

``render`` and ``animate`` take ``--scheduler ADDRESS`` (a Dask scheduler, e.g.
``tcp://head:8786``): the lights, or the frames, are then propagated on the cluster's workers
and this process writes the files (``warp_mas.distributed``; needs ``warp-mas[distributed]``).

Errors are one line on stderr and exit status 2 (MemoryError included). Every output is
reserved before any work (an output folder below a file, or an output that is one of the run's
inputs, is refused) and written to a temporary file that is renamed into place only when all
of them are complete: a failed or interrupted run leaves every earlier file exactly as it was
and removes only the temporary files it created. Ctrl-C exits with status 130, SIGTERM with
143. Warp, OpenEXR and Pillow are imported only once the arguments are known to be good.
"""

from __future__ import annotations

import argparse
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
    """Progress of a long launch on stderr: a tqdm bar (rate, ETA) on a terminal, otherwise
    (a log, a pipe) a plain line ``label: NN% (elapsed, ETA)`` in steps of 10%. Nothing is shown
    for runs that end within a second."""

    #: tqdm settings: redraw at most 4 times a second; the bar is cleared when done.
    BAR_OPTIONS = {"mininterval": 0.25, "leave": False, "dynamic_ncols": True, "unit_scale": True}

    def __init__(self, label: str, unit: str = "ray", stream=None):
        self.label = label
        self.unit = unit
        self.stream = sys.stderr if stream is None else stream
        self.start = time.perf_counter()
        self.last = -1
        self.bar = None

    def _is_terminal(self) -> bool:
        try:
            return self.stream.isatty()
        except (AttributeError, ValueError):
            return False

    def __call__(self, done: int, total: int):
        elapsed = time.perf_counter() - self.start
        if self.bar is None:
            if not self._is_terminal():
                self._line(done, total, elapsed)
                return
            if elapsed < 1.0 or done >= total:
                return
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=done, desc=f"  {self.label}", unit=self.unit, file=self.stream,
                            **self.BAR_OPTIONS)
        self.bar.update(done - self.bar.n)
        if done >= total:
            self.close()

    def _line(self, done: int, total: int, elapsed: float):
        percent = int(100 * done / max(total, 1))
        if elapsed < 1.0 or percent // 10 == self.last // 10:
            return
        self.last = percent
        eta = f", about {elapsed * (total - done) / done:.1f} s left" if done else ""
        print(f"  {self.label}: {percent:3d}% ({elapsed:.1f} s{eta})", file=self.stream, flush=True)

    def close(self):
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def _prepare_kernels(device, *tasks: str) -> None:
    """Start Warp quietly and load the kernels ``tasks`` need before anything is timed; a first
    run compiles them (announced, and timed on its own). Called once the arguments are good."""
    from .kernel_cache import load_kernels, modules_for
    from .quiet import init_warp, quiet_warp

    quiet_warp()  # no banner, no per-module lines
    init_warp(device)  # no CUDA driver notice unless a CUDA device was asked for
    report = load_kernels(modules_for(*tasks), device, announce=_say)
    if report["compiled"]:
        _say(f"compiled Warp kernels in {report['seconds']:.1f} s (kept in the kernel cache for later runs)")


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
    """Start Warp quietly (no banner; the CUDA driver notice only when a CUDA device is asked
    for), before any check that asks Warp about devices; then the Warp device named by
    --device (None: Warp's default), or a one-line error listing the devices there are."""
    import warp as wp

    from .quiet import init_warp, quiet_warp

    quiet_warp()
    init_warp(name)
    if name is None:
        return None

    try:
        return str(wp.get_device(name))
    except Exception:
        available = ", ".join(str(d) for d in wp.get_devices())
        raise CommandError(f"--device {name!r} is not available on this machine; devices: {available}") from None


def _check_memory(scene, device, command: str) -> None:
    """The propagation's memory, estimated before any work (every light's layer is kept)."""
    from .propagate import check_memory

    check_memory(scene, True, device, caller=f"warp-mas {command}")


def _check_threads(threads):
    """``--threads`` (or, without it, ``$WARP_MAS_THREADS``) checked before any work."""
    from .threads import resolve_threads

    if threads is not None and threads < 1:
        raise CommandError(f"--threads must be >= 1, got {threads}")
    resolve_threads(threads)


def _load(args):
    from .scenefile import load_scene

    return load_scene(args.scene)


def _client(args):
    """A ``dask.distributed.Client`` for ``--scheduler``, or None without it."""
    if getattr(args, "scheduler", None) is None:
        return None
    try:
        from distributed import Client
    except ImportError:
        raise CommandError("--scheduler needs dask.distributed: pip install 'warp-mas[distributed]'") from None
    try:
        client = Client(args.scheduler, timeout=args.connect_timeout)
    except (OSError, TimeoutError, ValueError) as exc:
        raise CommandError(f"--scheduler {args.scheduler!r}: cannot reach a Dask scheduler there ({exc})") from None
    workers = len(client.scheduler_info().get("workers", {}))
    _say(f"connected to the Dask scheduler at {args.scheduler} ({workers} worker(s))")
    return client


def _settings(args, scene):
    from .propagate import resolve_settings

    return resolve_settings(scene, args.method, args.combine, args.samples)


def _look(args) -> dict:
    """The preview settings of the command line: exposure, curve, gamma."""
    return {"exposure": args.exposure, "curve": args.curve, "gamma": args.gamma}


def _bounces(args, scene, method) -> int:
    """``--bounces`` (default: the scene's ``[render] bounces``), checked before any work."""
    from .propagate import resolve_bounces

    return resolve_bounces(scene, method, args.bounces)



def _header(scene, method: str, combine: str, samples: int, extra: str = "") -> None:
    """The first line of a command: what is about to be computed."""
    _say(f"{scene.name}: {'x'.join(map(str, scene.shape))} grid, {len(scene.lights)} light(s), "
         f"method={method}, combine={combine}" + (f", samples={samples}" if method == "exact" else "") + extra)



def _preview(scene, result, args):
    """The picture ``render`` writes: the 2D shading with its objects and lights, or the 3D
    scene through its camera."""
    from .previews import camera_view, shading_picture, view_picture

    if result.ndim == 2:
        return shading_picture(scene, result.shading, objects=args.objects, **_look(args))
    image, _, _ = camera_view(scene, result, exposure=args.exposure, device=args.device)
    return view_picture(image, curve=args.curve, gamma=args.gamma)


def cmd_render(args) -> None:
    scene = _load(args)
    method, combine, samples = _settings(args, scene)
    bounces = _bounces(args, scene, method)
    if bounces and getattr(args, "scheduler", None):
        raise CommandError("--bounces is not available with --scheduler yet: run it on this machine")
    device = _check_device(args.device)
    _check_memory(scene, device, "render")
    stem = Path(args.scene).stem
    outputs, (exr_temp, png_temp) = _outputs(args, scene, [f"{stem}.exr", f"{stem}.png"])
    with outputs:
        n_rays = "every cell" if method == "exact" else "the boundary cells"
        _header(scene, method, combine, samples, f", bounces={bounces}" if bounces else "")
        from .io.exr import write_exr
        from .io.preview import write_png
        from .propagate import propagate

        _prepare_kernels(device, method, *(["interreflection"] if bounces else []))
        client = _client(args)
        start = time.perf_counter()
        try:
            result = propagate(scene, method, combine, samples=samples, device=device,
                               progress=Progress(f"propagating toward {n_rays}",
                                                 "ray" if method == "bresenham" else "cell"),
                               client=client, threads=args.threads,
                               **({"bounces": bounces} if bounces else {}))
        finally:
            if client is not None:
                client.close()
        seconds = time.perf_counter() - start
        where = result.stats["device"]
        if "workers" in result.stats:
            where = f"{result.stats['workers']} Dask worker(s) ({where}, {result.stats['tasks']} task(s))"
        _say(f"propagated {result.stats['work']:,} ray steps in {seconds:.3f} s on {where}")
        write_exr(exr_temp, result)
        write_png(png_temp, _preview(scene, result, args))
    exr, png = outputs.final(exr_temp), outputs.final(png_temp)
    _say(f"wrote {exr} (linear HDR shading, {len(scene.lights)} per-light layer(s)"
         + (", direct and indirect layers)" if bounces else ")"))
    _say(f"wrote {png} (tone-mapped preview{', the camera view' if scene.ndim == 3 else ''})")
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

        _prepare_kernels(device, method)
        start = time.perf_counter()
        panels = {}
        t0 = time.perf_counter()
        panels[f"shadow mapping ({args.resolution} bins)"] = shadow_map(scene, resolution=args.resolution,
                                                                         combine=combine).shading
        t1 = time.perf_counter()
        panels["shadow volumes"] = shadow_volume(scene, combine=combine).shading
        t2 = time.perf_counter()
        panels[f"light ray-casting ({method})"] = propagate(scene, method, combine, samples=samples,
                                                            device=device, threads=args.threads).shading
        t3 = time.perf_counter()
        _say(f"{scene.name}: shadow mapping {t1 - t0:.3f} s, shadow volumes {t2 - t1:.3f} s, "
             f"ray casting {t3 - t2:.3f} s")
        from .previews import difference_picture, shading_exposure, shading_picture

        # One exposure for every panel (the ray casting's), so that their brightness compares.
        ray_casting = list(panels.values())[-1]
        look = dict(_look(args), exposure=shading_exposure(scene, ray_casting, args.exposure, gamma=args.gamma))
        images = [shading_picture(scene, shading, objects=args.objects, **look) for shading in panels.values()]
        images.append(difference_picture(ray_casting, panels["shadow volumes"]))
        labels = list(panels) + ["ray casting - shadow volumes"]
        write_png(png_temp, side_by_side(images, labels=labels, gap=8))
    _say(f"wrote {outputs.final(png_temp)} ({', '.join(labels)})")
    _say(f"done in {time.perf_counter() - start:.3f} s")


def cmd_animate(args) -> None:
    scene = _load(args)
    method, combine, samples = _settings(args, scene)
    if not scene.animation:
        raise CommandError(f"{args.scene} has no [[animation]] keyframes to animate")
    outdir = _check_outdir(args.outdir)
    device = _check_device(args.device)
    from .animate import animate

    _prepare_kernels(device, method, "incremental")
    client = _client(args)
    start = time.perf_counter()
    try:
        rows = animate(scene, outdir, method=method, combine=combine, samples=samples, device=device,
                       frames=args.frames, progress=_say, objects=args.objects, client=client,
                       inputs=[args.scene], threads=args.threads, **_look(args))
    finally:
        if client is not None:
            client.close()
    _say(f"wrote {len(rows)} frame(s) to {outdir} in {time.perf_counter() - start:.3f} s")


def cmd_view(args) -> None:
    scene = _load(args)
    if scene.ndim != 3:
        raise CommandError(f"view needs a 3D scene; {args.scene} is {scene.ndim}D with shape {scene.shape}")
    method, combine, samples = _settings(args, scene)
    bounces = _bounces(args, scene, method)
    device = _check_device(args.device)
    from .render import Camera
    from .render.view import check_view_memory

    camera = Camera.from_scene(scene)
    check_view_memory(camera, device)  # before propagating, not after
    _check_memory(scene, device, "view")
    stem = Path(args.scene).stem
    outputs, (exr_temp, png_temp) = _outputs(args, scene, [f"{stem}_view.exr", f"{stem}_view.png"])
    with outputs:
        from .io.exr import write_image_exr
        from .io.preview import write_png
        from .previews import camera_view, view_picture
        from .propagate import propagate

        _header(scene, method, combine, samples, (f", bounces={bounces}" if bounces else "")
                + f"; a {camera.size[1]}x{camera.size[0]} view")
        _prepare_kernels(device, method, "view", *(["interreflection"] if bounces else []))
        start = time.perf_counter()
        result = propagate(scene, method, combine, samples=samples, device=device,
                           progress=Progress("propagating", "ray" if method == "bresenham" else "cell"),
                           bounces=bounces, threads=args.threads)
        t1 = time.perf_counter()
        image, stops, camera = camera_view(scene, result, exposure=args.exposure, device=device, camera=camera,
                                          threads=args.threads)
        t2 = time.perf_counter()
        _say(f"{scene.name}: propagated in {t1 - start:.3f} s ({method}), rendered {image.shape[1]}x{image.shape[0]} "
             f"view in {t2 - t1:.3f} s")
        write_image_exr(exr_temp, image, attributes=_camera_attributes(camera, stops))
        write_png(png_temp, view_picture(image, curve=args.curve, gamma=args.gamma))
    _say(f"wrote {outputs.final(exr_temp)} (HDR view, exposure {stops:+.2f} stops, camera in the header)")
    _say(f"wrote {outputs.final(png_temp)} (tone-mapped)")


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text!r}")
    return value


def _camera_attributes(camera, stops: float) -> dict:
    """The camera and exposure of a view, as EXR header attributes (strings)."""
    def vec(v):
        return " ".join(f"{float(c):.9g}" for c in v)

    return {"camera_position": vec(camera.position), "camera_look_at": vec(camera.look_at),
            "camera_up": vec(camera.up), "camera_fov_deg": f"{camera.fov_deg:.9g}",
            "camera_size": f"{camera.size[0]} {camera.size[1]}", "exposure_stops": f"{stops:.9g}"}


def _exposure(text: str):
    if text == "auto":
        return "auto"
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number of stops or 'auto', got {text!r}") from None
    if not (abs(value) <= 64.0):
        raise argparse.ArgumentTypeError(f"must be within [-64, 64] stops, got {text!r}")
    return value


def _gamma(text: str):
    if text == "srgb":
        return "srgb"
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number > 0 or 'srgb', got {text!r}") from None
    if not (value > 0.0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"must be a number > 0 or 'srgb', got {text!r}")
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
        p.add_argument("--exposure", type=_exposure, default="auto",
                       help="preview exposure in stops, or 'auto' (default: the lit level shows as white)")
        p.add_argument("--curve", choices=["clamp", "aces", "reinhard"], default="clamp",
                       help="preview tone curve (default clamp: linear, white lit, black umbra)")
        p.add_argument("--gamma", type=_gamma, default=1.0,
                       help="preview display gamma, or 'srgb' (default 1: pixel value = shading, as in the paper)")
        p.add_argument("--no-objects", dest="objects", action="store_false",
                       help="2D previews: do not draw the objects over the shading")
        p.add_argument("--threads", type=int, default=None,
                       help="CPU threads (default: $WARP_MAS_THREADS, else every CPU this process may use)")

    def scheduler(p):
        p.add_argument("--scheduler", metavar="ADDRESS", default=None,
                       help="a Dask scheduler (tcp://host:8786): propagate on its workers, write the files here")
        p.add_argument("--connect-timeout", type=float, default=10.0, help="seconds to wait for --scheduler")

    def bounces(p):
        p.add_argument("--bounces", type=int, help="orders of diffuse reflection (needs --method exact and "
                                                   "physical falloff; default: the scene's [render] bounces, else 0)")

    p = sub.add_parser("render", help="propagate a scene; write EXR and a PNG preview")
    common(p)
    scheduler(p)
    bounces(p)
    p.set_defaults(func=cmd_render)
    p = sub.add_parser("compare", help="shadow mapping, shadow volumes and ray casting side by side (2D)")
    common(p)
    p.add_argument("--resolution", type=int, default=256, help="shadow map bins around each light")
    p.set_defaults(func=cmd_compare)
    p = sub.add_parser("animate", help="render the scene's keyframed animation incrementally")
    common(p)
    p.add_argument("--frames", type=_positive_int, default=None, help="number of frames (default: the scene's)")
    scheduler(p)
    p.set_defaults(func=cmd_animate)
    p = sub.add_parser("view", help="render a 3D scene from its [camera]")
    common(p)
    bounces(p)
    p.set_defaults(func=cmd_view)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        if not Path(args.scene).exists():
            raise CommandError(f"scene file {args.scene!r} does not exist")
        if not Path(args.scene).is_file():
            raise CommandError(f"scene file {args.scene!r} is not a file")
        _check_threads(args.threads)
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
