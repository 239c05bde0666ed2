"""Camera views of 3D scenes: a ray-marching kernel over the absorption grid and its shading.

One thread per pixel. The camera ray is clipped to the box of cells that absorb anything, then
walked cell by cell with the exact march's walk (``warp_mas.kernels.walk``), so every cell gets
the exact length ``l`` of the ray inside it; a cell the ray only touches at an edge or a corner
(``l = 0``) neither absorbs nor stops it. Per cell, by its absorption ``a`` (RGB, per cell length):

* empty (``a == 0`` in every channel): transparent, skipped;
* a *surface* (``min(a) >= opaque_threshold``, default 1: exactly the convention's opaque
  cells): the march stops there. The surface reflects the light arriving at it, which is the
  propagated shading of the cell *in front of the hit face* (the cell the ray came from): an
  opaque cell's own shading is 0 under both propagation methods, because the cell absorbs its
  own light. Where the hit face lies on the grid boundary (no cell in front) the hit cell's own
  shading is used. Surface radiance is ``color * (shading * max(0, n . l) + ambient * level)``:
  a diffuse surface of the cell's display colour (``colors``: by default
  ``warp_mas.palette.surface_colors``, the scene's albedo or a material colour) whose shadows
  come from the propagated shading, with ``n`` the face normal
  and ``l`` the unit direction from the hit point to the mean of the light positions, plus a
  constant, unshadowed fill light: ``level`` is the mean shading (RGB) of the cells that are not
  surfaces, so the fill follows the scene's light units and faces in shadow stay readable.
  When the scene has an ``albedo`` and the result a ``surface_irradiance`` (method ``"exact"``
  with physical falloff, any number of bounces), the hit face shows its own light instead:
  ``albedo * E`` (``pi`` times its Lambertian outgoing radiance), with ``E`` the irradiance on
  that face, direct plus reflected, so walls tint what they light (colour bleeding); the
  ambient fill is added as before.
* *semi-opaque* (anything else): an absorbing, lit medium. Extinction per channel
  ``sigma = -ln(1 - a)`` (a huge finite value for a channel with ``a = 1``), segment
  transmittance ``T_seg = exp(-sigma * l)``. Its scattering is grey: ``sigma_s = albedo *
  min_c(sigma_c)`` (the rest absorbs), so the medium glows in its own transmitted colour and a
  grey medium has single-scattering albedo ``albedo``. The segment adds the exact
  emission-absorption integral for a constant source,
  ``T_path * shading * (sigma_s / sigma) * (1 - T_seg)``, then ``T_path *= T_seg``.
  ``albedo = 0`` makes a pure filter (the background or surface behind is only multiplied by
  the transmittance).

Anti-aliasing: ``samples`` rays per pixel, each through a jittered point of its own stratum of
the pixel (the jitter is seeded by pixel and sample: the same image on every run), averaged.
One sample is one ray through the pixel centre.

The pixel is ``exposure * (scene radiance) + T_path * background``: the background (a sky
gradient, or a flat colour) is composited as given behind what the ray crossed, so a ray that
crosses nothing shows exactly the background colour. The march stops early once every channel
of ``T_path`` is below ``1e-6``, and crosses the empty space ahead of it in jumps, as the exact
march does (``warp_mas.bricks``: the cube of empty bricks ahead, read on entering a brick). The
jumps land on the very floats the cell-by-cell walk reaches, so the image is the same, bit for
bit; the 512^2 view of the 128^3 benchmark scene took 0.34 s on one thread instead of 0.50 s.
The output is linear HDR (no tone mapping).

The kernel has a single code path for every device.
"""

from __future__ import annotations

from numbers import Real

import numpy as np
import warp as wp

from ..bricks import brick_occupancy
from ..device_scene import absorbing_box, upload_bricks
from ..kernels.exact import jump_ahead, octant_base, other_brick
from ..kernels.walk import step_axis, step_cross, step_end, walk_begin, walk_misses
from ..result import Result
from ..scene import Scene
from ..threads import check_threads, parallel_launch, resolve_threads, threads_for
from .camera import Camera
from .image import ViewImage

wp.set_module_options({"enable_backward": False})

#: Extinction standing for a channel with ``a = 1`` (``exp(-1e30 * l)`` is 0 for any ``l``
#: above 1e-28, and a zero-length crossing adds 0, not ``inf * 0``).
OPAQUE_EXTINCTION = wp.constant(1.0e30)
#: The march stops when every channel of the path transmittance is below this.
MIN_TRANSMITTANCE = wp.constant(1.0e-6)
BIG = wp.constant(1.0e30)

#: Linear RGB colours of the default sky gradient along the camera's ``up``.
#: A dim evening sky, so that lit objects stand out in front of it (and it is not near white).
SKY_ZENITH = (0.03, 0.06, 0.16)
SKY_HORIZON = (0.16, 0.19, 0.26)
SKY_GROUND = (0.07, 0.065, 0.06)

#: Rays per pixel of a view (anti-aliasing), and the seed of their jitter.
DEFAULT_SAMPLES = 4
JITTER_SEED = 1234

BACKGROUND_FLAT = 0
BACKGROUND_SKY = 1


@wp.func
def background_color(d: wp.vec3, mode: int, flat: wp.vec3, up: wp.vec3, zenith: wp.vec3, horizon: wp.vec3,
                     ground: wp.vec3) -> wp.vec3:
    """Flat colour, or a sky gradient on the ray's component along ``up``: horizon to zenith
    above, horizon to ground (reached at 20 degrees below the horizon) underneath."""
    if mode == BACKGROUND_FLAT:
        return flat
    s = wp.dot(d, up)
    if s >= 0.0:
        return wp.lerp(horizon, zenith, s)
    return wp.lerp(horizon, ground, wp.min(-3.0 * s, 1.0))


@wp.func
def pixel_offset(row: int, col: int, w: int, sample: int, n_samples: int, seed: int) -> wp.vec2:
    """Where in its pixel sample ``sample`` of ``n_samples`` goes, ``(row, col)`` fractions:
    the centre for one sample; else a random point (seeded by pixel and sample, so the same
    on every run and device) in stratum ``sample`` of a ``ceil(sqrt(n)) ** 2`` grid."""
    if n_samples <= 1:
        return wp.vec2(0.5, 0.5)
    strata = int(wp.ceil(wp.sqrt(float(n_samples))))
    state = wp.rand_init(seed, (row * w + col) * n_samples + sample)
    u = (float(sample / strata) + wp.randf(state)) / float(strata)
    v = (float(sample % strata) + wp.randf(state)) / float(strata)
    return wp.vec2(u, v)


@wp.func
def extinction(a: float) -> float:
    if a >= 1.0:
        return OPAQUE_EXTINCTION
    return -wp.log(1.0 - a)


@wp.func
def scatter_ratio(sigma_s: float, sigma: float) -> float:
    if sigma > 0.0:
        return sigma_s / sigma
    return 0.0


@wp.func
def inside(c0: int, c1: int, c2: int, shape: wp.vec3i) -> bool:
    return c0 >= 0 and c1 >= 0 and c2 >= 0 and c0 < shape[0] and c1 < shape[1] and c2 < shape[2]


@wp.kernel
def render_view_kernel(
    absorption: wp.array3d(dtype=wp.vec3),
    shading: wp.array3d(dtype=wp.vec3),
    exitance: wp.array4d(dtype=wp.vec3),
    use_exitance: int,
    box_lo: wp.vec3i,
    box_hi: wp.vec3i,
    bricks: wp.array(dtype=wp.uint8),
    eye: wp.vec3,
    forward: wp.vec3,
    right: wp.vec3,
    up: wp.vec3,
    tan_half: float,
    aspect: float,
    light: wp.vec3,
    opaque_threshold: float,
    ambient: wp.vec3,
    albedo: float,
    exposure: float,
    bg_mode: int,
    bg_flat: wp.vec3,
    sky_zenith: wp.vec3,
    sky_horizon: wp.vec3,
    sky_ground: wp.vec3,
    colors: wp.array3d(dtype=wp.vec3),
    sample: int,
    n_samples: int,
    seed: int,
    row0: int,
    image: wp.array2d(dtype=wp.vec3),
):
    # launch index (i, col) renders image row row0 + i (CPU threads take slices of the rows)
    i, col = wp.tid()
    row = row0 + i
    h = image.shape[0]
    w = image.shape[1]
    jitter = pixel_offset(row, col, w, sample, n_samples, seed)
    sx = (2.0 * (float(col) + jitter[1]) / float(w) - 1.0) * tan_half * aspect
    sy = (1.0 - 2.0 * (float(row) + jitter[0]) / float(h)) * tan_half
    d = wp.normalize(forward + sx * right + sy * up)
    bg = background_color(d, bg_mode, bg_flat, up, sky_zenith, sky_horizon, sky_ground)

    radiance = wp.vec3(0.0)
    trans = wp.vec3(1.0)
    shape = wp.vec3i(absorption.shape[0], absorption.shape[1], absorption.shape[2])

    if box_hi[0] > box_lo[0] and box_hi[1] > box_lo[1] and box_hi[2] > box_lo[2]:
        walk = walk_begin(eye, d, BIG, box_lo, box_hi)
        if not walk_misses(walk):
            hit_axis = walk.entry_axis
            cell = walk.cell
            left = walk.left
            nxt = walk.next
            t = walk.t
            base = octant_base(walk.step, shape)
            going = int(1)
            entered = int(1)  # the ray has just entered a brick: look it up
            while going != 0:
                if entered != 0 and left[0] + left[1] + left[2] > 0:
                    entered = 0
                    # across the empty cube of bricks ahead in one jump: its cells add nothing
                    jumped, cell, left, nxt, t = jump_ahead(bricks, base, shape, eye, d, walk.step, cell, left, nxt, t)
                    if jumped != 0:
                        continue
                c0 = cell[0]
                c1 = cell[1]
                c2 = cell[2]
                axis = step_axis(left, nxt)
                t_next = step_end(nxt, axis, t, walk.t_end)
                seg = t_next - t
                a = absorption[c0, c1, c2]
                # a piece of length 0 (the ray touches the cell at an edge or corner) adds nothing
                if seg > 0.0 and wp.max(wp.max(a[0], a[1]), a[2]) > 0.0:
                    if wp.min(wp.min(a[0], a[1]), a[2]) >= opaque_threshold:
                        # Surface: the light arriving at the hit face, times a diffuse term.
                        n = -d
                        f0 = c0
                        f1 = c1
                        f2 = c2
                        if hit_axis >= 0:
                            n = wp.vec3(0.0)
                            n[hit_axis] = -float(walk.step[hit_axis])
                        if hit_axis == 0:
                            f0 = c0 - walk.step[0]
                        elif hit_axis == 1:
                            f1 = c1 - walk.step[1]
                        elif hit_axis == 2:
                            f2 = c2 - walk.step[2]
                        s = shading[c0, c1, c2]
                        if inside(f0, f1, f2, shape):
                            s = shading[f0, f1, f2]
                        hit = eye + d * t
                        to_light = light - hit
                        ndl = float(0.0)
                        if wp.length(to_light) > 0.0:
                            ndl = wp.max(wp.dot(n, wp.normalize(to_light)), 0.0)
                        lit = s * ndl
                        if use_exitance == 1 and hit_axis >= 0 and inside(f0, f1, f2, shape):
                            # face index: axis order, minus side then plus side
                            face = 2 * hit_axis
                            if walk.step[hit_axis] < 0:
                                face = face + 1
                            lit = wp.vec3(exitance[face, c0, c1, c2])
                            # the face's outgoing radiance times pi (albedo * E) already holds its colour
                            radiance += wp.cw_mul(trans, lit + wp.cw_mul(colors[c0, c1, c2], ambient))
                        else:
                            radiance += wp.cw_mul(trans, wp.cw_mul(colors[c0, c1, c2], lit + ambient))
                        trans = wp.vec3(0.0)
                        break
                    # Semi-opaque medium: exact emission-absorption over the segment.
                    sg = wp.vec3(extinction(a[0]), extinction(a[1]), extinction(a[2]))
                    sigma_s = albedo * wp.min(wp.min(sg[0], sg[1]), sg[2])
                    t_seg = wp.vec3(wp.exp(-sg[0] * seg), wp.exp(-sg[1] * seg), wp.exp(-sg[2] * seg))
                    ratio = wp.vec3(scatter_ratio(sigma_s, sg[0]), scatter_ratio(sigma_s, sg[1]),
                                    scatter_ratio(sigma_s, sg[2]))
                    emit = wp.cw_mul(wp.cw_mul(shading[c0, c1, c2], ratio), wp.vec3(1.0) - t_seg)
                    radiance += wp.cw_mul(trans, emit)
                    trans = wp.cw_mul(trans, t_seg)
                    if wp.max(wp.max(trans[0], trans[1]), trans[2]) < MIN_TRANSMITTANCE:
                        break
                if axis < 0:
                    going = 0
                else:
                    # Step into the next cell across the nearest boundary.
                    t = t_next
                    was = cell
                    cell, left, nxt = step_cross(eye, d, walk.step, cell, left, nxt, axis)
                    hit_axis = axis
                    if other_brick(was, cell):
                        entered = 1

    # Samples are accumulated, each with weight 1 / n_samples (one sample: written exactly).
    image[row, col] = image[row, col] + (radiance * exposure + wp.cw_mul(trans, bg)) / float(n_samples)


def _channel_extremes(absorption: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per cell, the largest and smallest absorption over the RGB channels."""
    r, g, b = absorption[..., 0], absorption[..., 1], absorption[..., 2]
    return np.maximum(np.maximum(r, g), b), np.minimum(np.minimum(r, g), b)


def _number(value, name: str, lo: float | None = None, hi: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, Real):
        raise TypeError(f"{name} must be a number, got {value!r}")
    value = float(value)
    if not np.isfinite(value) or (lo is not None and value < lo) or (hi is not None and value > hi):
        bounds = f"[{lo if lo is not None else '-inf'}, {hi if hi is not None else 'inf'}]"
        raise ValueError(f"{name} must be finite and in {bounds}, got {value!r}")
    return value


def _background(background) -> tuple[int, tuple[float, float, float]]:
    if isinstance(background, str):
        if background != "sky":
            raise ValueError(f"background must be 'sky' or an RGB colour (3 numbers >= 0), got {background!r}")
        return BACKGROUND_SKY, (0.0, 0.0, 0.0)
    try:
        rgb = np.asarray(background, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"background must be 'sky' or an RGB colour (3 numbers >= 0), got {background!r}") from None
    if rgb.shape != (3,) or not np.all(np.isfinite(rgb)) or rgb.min() < 0.0:
        raise ValueError(f"background must be 'sky' or an RGB colour (3 finite numbers >= 0), got {background!r}")
    return BACKGROUND_FLAT, tuple(float(v) for v in rgb.astype(np.float32))


def _shading_of(scene: Scene, result) -> np.ndarray:
    if isinstance(result, Result):
        shading = result.shading
    elif isinstance(result, np.ndarray):
        shading = result
    else:
        raise TypeError(f"result must be a warp_mas.Result or a shading array, got {type(result).__name__}")
    if tuple(shading.shape) != scene.shape + (3,):
        raise ValueError(f"result shading has shape {tuple(shading.shape)}, but the scene needs "
                         f"{scene.shape + (3,)}")
    return np.ascontiguousarray(shading, dtype=np.float32)


def _check_scene(scene) -> None:
    if not isinstance(scene, Scene):
        raise TypeError(f"scene must be a warp_mas.Scene, got {type(scene).__name__}")
    if scene.ndim != 3:
        raise ValueError(f"render_view needs a 3D scene (nz, ny, nx), got grid shape {scene.shape!r}")


def _check_camera(scene: Scene, camera) -> Camera:
    if camera is None:
        return Camera.from_scene(scene)
    if not isinstance(camera, Camera):
        raise TypeError(f"camera must be a warp_mas.render.Camera, got {type(camera).__name__}")
    return camera


def _check_options(exposure, ambient, albedo) -> tuple[float, float, float]:
    return (_number(exposure, "exposure", 0.0), _number(ambient, "ambient", 0.0, 1.0),
            _number(albedo, "albedo", 0.0, 1.0))


def _check_samples(samples) -> int:
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)):
        raise TypeError(f"samples must be an int, got {samples!r}")
    if not 1 <= int(samples) <= 1024:
        raise ValueError(f"samples must be in [1, 1024] rays per pixel, got {samples!r}")
    return int(samples)


def _colors_of(scene: Scene, colors) -> np.ndarray:
    """The display colour of every cell: ``"material"`` (``palette.surface_colors``), ``None``
    (white) or a grid-shaped RGB array in ``[0, 1]``."""
    if colors is None:
        return np.ones(scene.shape + (3,), np.float32)
    if isinstance(colors, str):
        if colors != "material":
            raise ValueError(f"colors must be 'material', None or an RGB array of shape {scene.shape + (3,)}, "
                             f"got {colors!r}")
        from ..palette import surface_colors

        return surface_colors(scene)
    arr = np.asarray(colors, dtype=np.float32)
    if arr.shape != scene.shape + (3,) or not np.all(np.isfinite(arr)) or arr.min() < 0.0 or arr.max() > 1.0:
        raise ValueError(f"colors must be 'material', None or an RGB array of shape {scene.shape + (3,)} "
                         f"with values in [0, 1], got shape {arr.shape}")
    return np.ascontiguousarray(arr)


def _check_threshold(opaque_threshold) -> float:
    value = _number(opaque_threshold, "opaque_threshold", 0.0, 1.0)
    if value <= 0.0:
        raise ValueError(f"opaque_threshold must be in (0, 1], got {opaque_threshold!r}")
    return value


#: Bytes per pixel of a view: the float32 RGB image on the device and its copy on the host.
BYTES_PER_PIXEL = 2 * 3 * 4


def check_view_memory(camera: Camera, device=None) -> None:
    """Refuse a view whose image cannot fit in the memory available (before any work)."""
    from ..memory import require

    h, w = camera.size
    require(h * w * BYTES_PER_PIXEL, f"a view of Camera.size = ({h}, {w})",
            "use a smaller Camera.size (camera.size in the scene file)", device=device)


def _exitance_of(scene: Scene, result) -> np.ndarray | None:
    """``albedo * surface_irradiance`` per face ``(6, nz, ny, nx, 3)``, or None when the scene
    has no albedo or the result no surface irradiance (a shading array, Bresenham, falloff
    without physical units)."""
    if getattr(scene, "albedo", None) is None or not isinstance(result, Result):
        return None
    try:
        irradiance = result.surface_irradiance
    except ValueError:
        return None
    return np.ascontiguousarray(irradiance * scene.albedo[None], dtype=np.float32)


class ViewRenderer:
    """A 3D scene and its shading uploaded to a device once, for rendering many views.

    ``render_view`` is ``ViewRenderer(scene, result, ...).render(camera, ...)``; keep a
    ``ViewRenderer`` to render several cameras (a turntable, an interactive view) of the same
    shading without uploading it again. Arguments as in ``render_view``.
    """

    def __init__(self, scene: Scene, result, *, opaque_threshold: float = 1.0, colors="material", device=None,
                 threads=None):
        _check_scene(scene)
        #: CPU threads the render kernel is split over (``warp_mas.threads``).
        self.threads = resolve_threads(threads)
        shading = _shading_of(scene, result)
        cell_colors = _colors_of(scene, colors)
        self.opaque_threshold = _check_threshold(opaque_threshold)
        self.scene = scene
        self.device = wp.get_device(device)
        largest, smallest = _channel_extremes(scene.absorption)
        self.box_lo, self.box_hi = absorbing_box(scene.absorption, self.threads)
        #: Per octant and brick of cells, the empty cube of bricks ahead (``warp_mas.bricks``):
        #: what the rays jump across before they meet anything.
        self.bricks = upload_bricks(brick_occupancy(scene.absorption, scene.absorption.shape[:3], self.threads),
                                    scene.absorption.shape[:3], self.device)
        self.light = scene.light_positions.astype(np.float64).mean(axis=0)
        free = (smallest < self.opaque_threshold).astype(np.float32)
        n_free = float(free.sum(dtype=np.float64))
        #: Mean shading of the cells that are not surfaces: the unit of the ambient fill light.
        self.level = (np.einsum("kij,kijc->c", free, shading, dtype=np.float64) / n_free if n_free > 0
                      else np.zeros(3))
        self.absorption = wp.array(scene.absorption, dtype=wp.vec3, device=self.device)
        self.shading = wp.array(shading, dtype=wp.vec3, device=self.device)
        self.colors = wp.array(cell_colors, dtype=wp.vec3, device=self.device)
        exitance = _exitance_of(scene, result)
        self.use_exitance = int(exitance is not None)
        if exitance is None:
            exitance = np.zeros((1, 1, 1, 1, 3), np.float32)
        self.exitance = wp.array(exitance, dtype=wp.vec3, device=self.device)

    def launch(self, camera: Camera, image: wp.array, *, background="sky", exposure: float = 1.0,
               ambient: float = 0.1, albedo: float = 0.5, samples: int = DEFAULT_SAMPLES) -> wp.array:
        """Render into ``image`` (a ``(h, w)`` ``wp.vec3`` array on the renderer's device,
        ``camera.size``; overwritten) without copying back; returns ``image``."""
        camera = _check_camera(self.scene, camera)
        exposure, ambient, albedo = _check_options(exposure, ambient, albedo)
        samples = _check_samples(samples)
        bg_mode, bg_flat = _background(background)
        if tuple(image.shape) != camera.size:
            raise ValueError(f"image has shape {tuple(image.shape)}, but camera.size is {camera.size}")
        forward, right, up = camera.basis()
        image.zero_()
        for sample in range(samples):
            parallel_launch(
                render_view_kernel,
                dim=camera.size,
                inputs=[
                    self.absorption, self.shading, self.exitance, self.use_exitance,
                    wp.vec3i(*self.box_lo), wp.vec3i(*self.box_hi), self.bricks,
                    wp.vec3(*camera.position), wp.vec3(*forward), wp.vec3(*right), wp.vec3(*up),
                    float(np.tan(np.radians(camera.fov_deg) * 0.5)), float(camera.aspect), wp.vec3(*self.light),
                    self.opaque_threshold, wp.vec3(*(ambient * self.level)), albedo, exposure,
                    bg_mode, wp.vec3(*bg_flat), wp.vec3(*SKY_ZENITH), wp.vec3(*SKY_HORIZON), wp.vec3(*SKY_GROUND),
                    self.colors, sample, samples, JITTER_SEED, 0,
                ],
                outputs=[image],
                device=self.device,
                threads=threads_for(camera.size[0] * camera.size[1], "segments", self.threads),  # a ray per pixel
                offset="row0",
            )
        return image

    def render(self, camera: Camera | None = None, *, background="sky", exposure: float = 1.0,
               ambient: float = 0.1, albedo: float = 0.5, samples: int = DEFAULT_SAMPLES) -> np.ndarray:
        """The view from ``camera`` (default ``Camera.from_scene``), float32 ``(h, w, 3)``, as a
        :class:`~warp_mas.render.image.ViewImage` (an ndarray that notebooks show as a picture)."""
        camera = _check_camera(self.scene, camera)
        _check_options(exposure, ambient, albedo)
        _check_samples(samples)
        _background(background)
        check_view_memory(camera, self.device)
        image = wp.empty(camera.size, dtype=wp.vec3, device=self.device)
        self.launch(camera, image, background=background, exposure=exposure, ambient=ambient, albedo=albedo,
                    samples=samples)
        return image.numpy().view(ViewImage)


def render_view(
    scene: Scene,
    result,
    camera: Camera | None = None,
    *,
    background="sky",
    exposure: float = 1.0,
    ambient: float = 0.1,
    albedo: float = 0.5,
    opaque_threshold: float = 1.0,
    colors="material",
    samples: int = DEFAULT_SAMPLES,
    device=None,
    threads: int | None = None,
) -> np.ndarray:
    """Render a camera view of a 3D scene lit by its propagated shading.

    Parameters
    ----------
    scene : Scene
        A 3D scene (absorption ``(nz, ny, nx, 3)`` and lights).
    result : Result or ndarray
        The scene's propagation (``wm.propagate``), or its shading volume
        ``(nz, ny, nx, 3)`` directly; uploaded to ``device`` once per call.
    camera : Camera, optional
        Default ``Camera.from_scene(scene)``: the scene's ``[camera]`` table or a 3/4 view from
        above framing the whole grid.
    background : "sky" or sequence of 3 float, optional
        What rays that leave the scene show: a sky gradient along the camera's up, or this flat
        linear RGB colour. Composited as given behind the scene (not scaled by ``exposure``).
    exposure : float, optional
        Linear factor (``>= 0``) on the scene's radiance (surfaces and media).
    ambient : float, optional
        In ``[0, 1]``: strength of the unshadowed fill light on surfaces, relative to the mean
        shading of the non-surface cells (0: surfaces are lit by the propagation only).
    albedo : float, optional
        In ``[0, 1]``: single-scattering albedo of the grey part of a medium's extinction
        (0: pure absorbing filter; 1: a grey medium glows with all the light it stops).
    opaque_threshold : float, optional
        In ``(0, 1]``: a cell whose absorption is at least this in every channel is a surface.
    colors : "material", None or array_like, optional
        The diffuse colour of each surface cell, ``(nz, ny, nx, 3)`` in ``[0, 1]``:
        ``"material"`` (default) the scene's albedo where it has one, else a colour per object
        (``warp_mas.palette.surface_colors``); ``None`` white.
    samples : int, optional
        Rays per pixel, in ``[1, 1024]``: jittered within strata of the pixel and averaged
        (anti-aliasing); 1 is one ray through the pixel centre.
    device : str, optional
        Warp device; default Warp's default device.
    threads : int, optional
        CPU threads the render is split over (by image rows), at most (a small image uses
        fewer); default ``WARP_MAS_THREADS``, else every CPU this process may use. The image is
        the same for every thread count.

    Returns
    -------
    ViewImage (an ndarray) of float32, shape ``(h, w, 3)``
        Linear HDR RGB; row 0 is the top of the image. A notebook shows it tone-mapped.

    Raises
    ------
    ValueError, TypeError
        Before anything is uploaded: a 2D scene, a shading of the wrong shape, an invalid
        camera, background or option.
    """
    _check_scene(scene)
    _shading_of(scene, result)
    camera = _check_camera(scene, camera)
    _check_options(exposure, ambient, albedo)
    _check_threshold(opaque_threshold)
    _check_samples(samples)
    _background(background)
    check_view_memory(camera, device)
    check_threads(threads)
    renderer = ViewRenderer(scene, result, opaque_threshold=opaque_threshold, colors=colors, device=device,
                            threads=threads)
    return renderer.render(camera, background=background, exposure=exposure, ambient=ambient, albedo=albedo,
                           samples=samples)
