"""The ``warp-mas`` command line.

    warp-mas render  SCENE.toml -o OUTDIR   # OUTDIR/<stem>.exr and a tone-mapped <stem>.png
    warp-mas compare SCENE.toml -o OUTDIR   # shadow mapping | shadow volumes | ray casting
    warp-mas animate SCENE.toml -o OUTDIR   # one EXR per frame, a preview GIF, incremental
    warp-mas view    SCENE.toml -o OUTDIR   # a camera view of a 3D scene: <stem>_view.png/.exr

``render`` and ``animate`` take ``--scheduler ADDRESS`` (a Dask scheduler, e.g.
``tcp://head:8786``): the lights, or the frames, are then propagated on the cluster's workers
and this process writes the files (``warp_mas.distributed``; needs ``warp-mas[distributed]``).

Errors are one line on stderr and exit status 2; nothing is left behind. Warp, OpenEXR and
Pillow are imported only once the arguments are known to be good.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

EXIT_ERROR = 2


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


class Outputs:
    """Files written by one command: removed again if the command fails part way."""

    def __init__(self, outdir: Path):
        self.outdir = outdir
        self.created_dir = not outdir.exists()
        self.paths: list[Path] = []

    def path(self, name: str) -> Path:
        path = self.outdir / name
        self.paths.append(path)
        return path

    def rollback(self):
        for path in self.paths:
            path.unlink(missing_ok=True)
        if self.created_dir:
            try:
                self.outdir.rmdir()
            except OSError:
                pass


def _check_outdir(outdir: str) -> Path:
    path = Path(outdir)
    if path.exists() and not path.is_dir():
        raise CommandError(f"-o/--outdir {outdir!r} exists and is not a folder")
    return path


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
    outputs = Outputs(_check_outdir(args.outdir))
    stem = Path(args.scene).stem
    n_rays = "every cell" if method == "exact" else "the boundary cells"
    _header(scene, method, combine, samples)
    from .io.exr import write_exr
    from .io.preview import write_png
    from .propagate import propagate

    _prepare_kernels(args.device, method)
    client = _client(args)
    start = time.perf_counter()
    try:
        result = propagate(scene, method, combine, samples=samples, device=args.device,
                           progress=Progress(f"propagating toward {n_rays}", "ray" if method == "bresenham" else "cell"),
                           client=client)
    finally:
        if client is not None:
            client.close()
    seconds = time.perf_counter() - start
    where = result.stats["device"]
    if "workers" in result.stats:
        where = f"{result.stats['workers']} Dask worker(s) ({where}, {result.stats['tasks']} task(s))"
    _say(f"propagated {result.stats['work']:,} ray steps in {seconds:.3f} s on {where}")
    try:
        outputs.outdir.mkdir(parents=True, exist_ok=True)
        exr = write_exr(outputs.path(f"{stem}.exr"), result)
        png = write_png(outputs.path(f"{stem}.png"), _preview(scene, result, args))
    except BaseException:
        outputs.rollback()
        raise
    _say(f"wrote {exr} (linear HDR shading, {len(scene.lights)} per-light layer(s))")
    _say(f"wrote {png} (tone-mapped preview{', the camera view' if scene.ndim == 3 else ''})")
    _say(f"done in {time.perf_counter() - start:.3f} s")


def cmd_compare(args) -> None:
    scene = _load(args)
    if scene.ndim != 2:
        raise CommandError(f"compare needs a 2D scene; {args.scene} is {scene.ndim}D with shape {scene.shape}")
    method, combine, samples = _settings(args, scene)
    if args.resolution < 1:
        raise CommandError(f"--resolution must be >= 1, got {args.resolution}")
    outputs = Outputs(_check_outdir(args.outdir))
    stem = Path(args.scene).stem
    from .classic import shadow_map, shadow_volume
    from .display import side_by_side
    from .io.preview import write_png
    from .propagate import propagate

    _prepare_kernels(args.device, method)
    start = time.perf_counter()
    panels = {}
    t0 = time.perf_counter()
    panels[f"shadow mapping ({args.resolution} bins)"] = shadow_map(scene, resolution=args.resolution, combine=combine).shading
    t1 = time.perf_counter()
    panels["shadow volumes"] = shadow_volume(scene, combine=combine).shading
    t2 = time.perf_counter()
    panels[f"light ray-casting ({method})"] = propagate(scene, method, combine, samples=samples, device=args.device).shading
    t3 = time.perf_counter()
    _say(f"{scene.name}: shadow mapping {t1 - t0:.3f} s, shadow volumes {t2 - t1:.3f} s, ray casting {t3 - t2:.3f} s")
    from .previews import difference_picture, shading_exposure, shading_picture

    # One exposure for every panel (the ray casting's), so that their brightness compares.
    ray_casting = list(panels.values())[-1]
    look = dict(_look(args), exposure=shading_exposure(scene, ray_casting, args.exposure, gamma=args.gamma))
    images = [shading_picture(scene, shading, objects=args.objects, **look) for shading in panels.values()]
    images.append(difference_picture(ray_casting, panels["shadow volumes"]))
    labels = list(panels) + ["ray casting - shadow volumes"]
    try:
        outputs.outdir.mkdir(parents=True, exist_ok=True)
        png = write_png(outputs.path(f"{stem}_compare.png"), side_by_side(images, labels=labels, gap=8))
    except BaseException:
        outputs.rollback()
        raise
    _say(f"wrote {png} ({', '.join(labels)})")
    _say(f"done in {time.perf_counter() - start:.3f} s")


def cmd_animate(args) -> None:
    scene = _load(args)
    method, combine, samples = _settings(args, scene)
    if not scene.animation:
        raise CommandError(f"{args.scene} has no [[animation]] keyframes to animate")
    outdir = _check_outdir(args.outdir)
    from .animate import animate

    _prepare_kernels(args.device, method, "incremental")
    client = _client(args)
    start = time.perf_counter()
    try:
        rows = animate(scene, outdir, method=method, combine=combine, samples=samples, device=args.device,
                       frames=args.frames, progress=_say, objects=args.objects, client=client, **_look(args))
    finally:
        if client is not None:
            client.close()
    _say(f"wrote {len(rows)} frame(s) to {outdir} in {time.perf_counter() - start:.3f} s")


def cmd_view(args) -> None:
    scene = _load(args)
    if scene.ndim != 3:
        raise CommandError(f"view needs a 3D scene; {args.scene} is {scene.ndim}D with shape {scene.shape}")
    method, combine, samples = _settings(args, scene)
    outputs = Outputs(_check_outdir(args.outdir))
    stem = Path(args.scene).stem
    from .io.preview import write_png
    from .io.exr import write_image_exr
    from .previews import camera_view, view_picture
    from .propagate import propagate
    from .render import Camera

    camera = Camera.from_scene(scene)
    _header(scene, method, combine, samples, f"; a {camera.size[1]}x{camera.size[0]} view")
    _prepare_kernels(args.device, method, "view")
    start = time.perf_counter()
    result = propagate(scene, method, combine, samples=samples, device=args.device,
                       progress=Progress("propagating", "ray" if method == "bresenham" else "cell"))
    t1 = time.perf_counter()
    image, stops, camera = camera_view(scene, result, exposure=args.exposure, device=args.device, camera=camera)
    t2 = time.perf_counter()
    _say(f"{scene.name}: propagated in {t1 - start:.3f} s ({method}), rendered {image.shape[1]}x{image.shape[0]} "
         f"view in {t2 - t1:.3f} s")
    try:
        outputs.outdir.mkdir(parents=True, exist_ok=True)
        exr = write_image_exr(outputs.path(f"{stem}_view.exr"), image, attributes=_camera_attributes(camera, stops))
        png = write_png(outputs.path(f"{stem}_view.png"), view_picture(image, curve=args.curve, gamma=args.gamma))
    except BaseException:
        outputs.rollback()
        raise
    _say(f"wrote {exr} (HDR view, exposure {stops:+.2f} stops, camera in the header)")
    _say(f"wrote {png} (tone-mapped)")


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
        p.add_argument("--samples", type=int, help="sub-cell samples for --method exact")
        p.add_argument("--device", default=None, help="Warp device, e.g. cpu or cuda:0 (default: Warp's default)")
        p.add_argument("--exposure", type=_exposure, default="auto",
                       help="preview exposure in stops, or 'auto' (default: the lit level shows as white)")
        p.add_argument("--curve", choices=["clamp", "aces", "reinhard"], default="clamp",
                       help="preview tone curve (default clamp: linear, white lit, black umbra)")
        p.add_argument("--gamma", type=_gamma, default=1.0,
                       help="preview display gamma, or 'srgb' (default 1: pixel value = shading, as in the paper)")
        p.add_argument("--no-objects", dest="objects", action="store_false",
                       help="2D previews: do not draw the objects over the shading")

    def scheduler(p):
        p.add_argument("--scheduler", metavar="ADDRESS", default=None,
                       help="a Dask scheduler (tcp://host:8786): propagate on its workers, write the files here")
        p.add_argument("--connect-timeout", type=float, default=10.0, help="seconds to wait for --scheduler")

    p = sub.add_parser("render", help="propagate a scene; write EXR and a PNG preview")
    common(p)
    scheduler(p)
    p.set_defaults(func=cmd_render)
    p = sub.add_parser("compare", help="shadow mapping, shadow volumes and ray casting side by side (2D)")
    common(p)
    p.add_argument("--resolution", type=int, default=256, help="shadow map bins around each light")
    p.set_defaults(func=cmd_compare)
    p = sub.add_parser("animate", help="render the scene's keyframed animation incrementally")
    common(p)
    p.add_argument("--frames", type=int, default=None, help="number of frames (default: the scene's)")
    scheduler(p)
    p.set_defaults(func=cmd_animate)
    p = sub.add_parser("view", help="render a 3D scene from its [camera]")
    common(p)
    p.set_defaults(func=cmd_view)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if not Path(args.scene).is_file():
            raise CommandError(f"scene file {args.scene!r} does not exist")
        args.func(args)
    except (CommandError, ValueError, TypeError, OSError) as exc:
        print(f"warp-mas: error: {exc}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        print("warp-mas: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
