"""The ``warp-mas`` command line.

    warp-mas render  SCENE.toml -o OUTDIR   # OUTDIR/<stem>.exr and a tone-mapped <stem>.png
    warp-mas compare SCENE.toml -o OUTDIR   # shadow mapping | shadow volumes | ray casting
    warp-mas animate SCENE.toml -o OUTDIR   # one EXR per frame, a preview GIF, incremental
    warp-mas view    SCENE.toml -o OUTDIR   # a camera view of a 3D scene: <stem>_view.png/.exr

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


def _check_threads(threads):
    """``--threads`` (or, without it, ``$WARP_MAS_THREADS``) checked before any work."""
    from .threads import resolve_threads

    if threads is not None and threads < 1:
        raise CommandError(f"--threads must be >= 1, got {threads}")
    resolve_threads(threads)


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
    outputs = Outputs(_check_outdir(args.outdir))
    stem = Path(args.scene).stem
    n_rays = "every cell" if method == "exact" else "the boundary cells"
    _say(f"{scene.name}: {'x'.join(map(str, scene.shape))} grid, {len(scene.lights)} light(s), "
         f"method={method}, combine={combine}" + (f", samples={samples}" if method == "exact" else ""))
    from .io.exr import write_exr
    from .io.preview import write_png
    from .propagate import propagate

    start = time.perf_counter()
    result = propagate(scene, method, combine, samples=samples, device=args.device,
                       progress=Progress(f"propagating toward {n_rays}"), threads=args.threads)
    seconds = time.perf_counter() - start
    _say(f"propagated {result.stats['work']:,} ray steps in {seconds:.3f} s on {result.stats['device']}")
    try:
        outputs.outdir.mkdir(parents=True, exist_ok=True)
        exr = write_exr(outputs.path(f"{stem}.exr"), result)
        png = write_png(outputs.path(f"{stem}.png"), _preview(result, args.exposure))
    except BaseException:
        outputs.rollback()
        raise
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
    outputs = Outputs(_check_outdir(args.outdir))
    stem = Path(args.scene).stem
    from .classic import shadow_map, shadow_volume
    from .display import side_by_side
    from .io.preview import write_png
    from .propagate import propagate

    start = time.perf_counter()
    panels = {}
    t0 = time.perf_counter()
    panels[f"shadow mapping ({args.resolution} bins)"] = shadow_map(scene, resolution=args.resolution, combine=combine).shading
    t1 = time.perf_counter()
    panels["shadow volumes"] = shadow_volume(scene, combine=combine).shading
    t2 = time.perf_counter()
    panels[f"light ray-casting ({method})"] = propagate(scene, method, combine, samples=samples, device=args.device,
                                                        threads=args.threads).shading
    t3 = time.perf_counter()
    _say(f"{scene.name}: shadow mapping {t1 - t0:.3f} s, shadow volumes {t2 - t1:.3f} s, ray casting {t3 - t2:.3f} s")
    images = [_preview_2d(shading, args.exposure) for shading in panels.values()]
    try:
        outputs.outdir.mkdir(parents=True, exist_ok=True)
        png = write_png(outputs.path(f"{stem}_compare.png"), side_by_side(images, labels=list(panels)))
    except BaseException:
        outputs.rollback()
        raise
    _say(f"wrote {png} ({', '.join(panels)})")
    _say(f"done in {time.perf_counter() - start:.3f} s")


def cmd_animate(args) -> None:
    scene = _load(args)
    method, combine, samples = _settings(args, scene)
    if not scene.animation:
        raise CommandError(f"{args.scene} has no [[animation]] keyframes to animate")
    outdir = _check_outdir(args.outdir)
    from .animate import animate

    start = time.perf_counter()
    rows = animate(scene, outdir, method=method, combine=combine, samples=samples, device=args.device,
                   frames=args.frames, progress=_say, exposure=args.exposure, threads=args.threads)
    _say(f"wrote {len(rows)} frame(s) to {outdir} in {time.perf_counter() - start:.3f} s")


def cmd_view(args) -> None:
    scene = _load(args)
    if scene.ndim != 3:
        raise CommandError(f"view needs a 3D scene; {args.scene} is {scene.ndim}D with shape {scene.shape}")
    method, combine, samples = _settings(args, scene)
    outputs = Outputs(_check_outdir(args.outdir))
    stem = Path(args.scene).stem
    from .display import tonemap
    from .io.preview import write_png
    from .io.exr import write_image_exr
    from .propagate import propagate
    from .render import Camera, render_view

    camera = Camera.from_scene(scene)
    start = time.perf_counter()
    result = propagate(scene, method, combine, samples=samples, device=args.device, progress=Progress("propagating"),
                       threads=args.threads)
    t1 = time.perf_counter()
    image = render_view(scene, result, camera, device=args.device, threads=args.threads)
    t2 = time.perf_counter()
    _say(f"{scene.name}: propagated in {t1 - start:.3f} s ({method}), rendered {image.shape[1]}x{image.shape[0]} "
         f"view in {t2 - t1:.3f} s")
    try:
        outputs.outdir.mkdir(parents=True, exist_ok=True)
        exr = write_image_exr(outputs.path(f"{stem}_view.exr"), image)
        png = write_png(outputs.path(f"{stem}_view.png"), tonemap(image, exposure=args.exposure))
    except BaseException:
        outputs.rollback()
        raise
    _say(f"wrote {exr} (HDR view)")
    _say(f"wrote {png} (tone-mapped)")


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
        p.add_argument("--exposure", type=float, default=0.0, help="preview exposure in stops")
        p.add_argument("--threads", type=int, default=None,
                       help="CPU threads (default: $WARP_MAS_THREADS, else every CPU this process may use)")

    p = sub.add_parser("render", help="propagate a scene; write EXR and a PNG preview")
    common(p)
    p.set_defaults(func=cmd_render)
    p = sub.add_parser("compare", help="shadow mapping, shadow volumes and ray casting side by side (2D)")
    common(p)
    p.add_argument("--resolution", type=int, default=256, help="shadow map bins around each light")
    p.set_defaults(func=cmd_compare)
    p = sub.add_parser("animate", help="render the scene's keyframed animation incrementally")
    common(p)
    p.add_argument("--frames", type=int, default=None, help="number of frames (default: the scene's)")
    p.set_defaults(func=cmd_animate)
    p = sub.add_parser("view", help="render a 3D scene from its [camera]")
    common(p)
    p.set_defaults(func=cmd_view)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        from .quiet import quiet_warp

        quiet_warp()
        if not Path(args.scene).is_file():
            raise CommandError(f"scene file {args.scene!r} does not exist")
        _check_threads(args.threads)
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
