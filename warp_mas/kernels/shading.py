"""Step 3 of the paper: reduce the blackboard to one value per cell.

Per light and cell, the mean transmittance of the rays (or sub-cell samples) recorded there,
times the light's ``intensity * color`` and distance falloff; then the lights are combined
(mean: the paper's soft-shadow composition; sum: irradiance). The blackboard holds fixed-point
sums, so the result does not depend on the order rays were deposited in.

The lights' combination is fixed point too: each light's value (float64) is rounded to an
integer multiple of ``1 / scale`` and the integers are summed, so the combined shading is the
same whichever lights are summed first -- in one launch, in batches of lights on one device, or
in batches on the workers of a cluster whose integer totals are added afterwards. ``scale`` is
a power of two chosen from all the scene's lights (``warp_mas.propagate.combine_constants``) so
that no sum can overflow; what is lost is below ``2**-61`` times the brightest possible sum.
"""

from typing import Any

import warp as wp

from .records import mean_transmittance, record_count, vec4l, vec4d


def row_span(device, nx: int) -> int:
    """Cells per thread along x for the shading launch: a row on the CPU, one on a GPU."""
    return nx if device.is_cpu else 1

FALLOFF_CODES = {"none": 0, "inverse": 1, "inverse_square": 2}

#: Distances below half a cell are clamped so that the light's own cell stays finite.
MIN_DISTANCE = wp.constant(0.5)

#: The largest value ``falloff_factor`` takes per falloff code (at ``MIN_DISTANCE``).
FALLOFF_MAX = {0: 1.0, 1: 2.0, 2: 4.0}

#: The combined shading's fixed-point sums: ``(r, g, b)`` as int64, in units of ``1 / scale``.
vec3l = wp.types.vector(length=3, dtype=wp.int64)


@wp.func
def to_fixed(value: wp.vec3d, scale: wp.float64) -> vec3l:
    """``value * scale`` rounded to the nearest integer (values are >= 0)."""
    half = wp.float64(0.5)
    return vec3l(wp.int64(value[0] * scale + half), wp.int64(value[1] * scale + half),
                 wp.int64(value[2] * scale + half))


@wp.func
def from_fixed(total: vec3l, factor: wp.float64) -> wp.vec3:
    """The float32 shading of a fixed-point total: ``total * factor`` (``factor``: the combine
    weight over ``scale``), one rounding from float64. NumPy's ``(total.astype(float64) *
    factor).astype(float32)`` is the same arithmetic (``warp_mas.distributed`` relies on it)."""
    return wp.vec3(wp.vec3d(wp.float64(total[0]), wp.float64(total[1]), wp.float64(total[2])) * factor)


@wp.func
def falloff_factor(code: int, p: wp.vec3d, q: wp.vec3d) -> wp.float64:
    one = wp.float64(1.0)
    if code == 0:
        return one
    r = wp.max(wp.length(q - p), wp.float64(MIN_DISTANCE))
    if code == 1:
        return one / r
    return one / (r * r)


@wp.func
def light_value(rec: Any, code: int, position: wp.vec3d, radiance: wp.vec3d, z: int, y: int, x: int) -> wp.vec3d:
    """One light's hard shading of cell ``(z, y, x)`` from its record, in float64: 0 where no
    ray was recorded (as ``radiance * 0 * falloff`` would be), the distance to the light only
    for a falloff (``code != 0``)."""
    if record_count(rec) == 0:
        return wp.vec3d(wp.float64(0.0))
    f = wp.float64(1.0)
    if code != 0:
        centre = wp.vec3d(wp.float64(z) + wp.float64(0.5), wp.float64(y) + wp.float64(0.5),
                          wp.float64(x) + wp.float64(0.5))
        f = falloff_factor(code, position, centre)
    return wp.cw_mul(radiance, mean_transmittance(rec)) * f


@wp.func
def shade_cell(
    records: wp.array2d(dtype=Any),
    shape: wp.vec3i,
    z: int,
    y: int,
    x: int,
    light_positions: wp.array(dtype=wp.vec3d),
    light_radiance: wp.array(dtype=wp.vec3),
    light_falloff: wp.array(dtype=wp.int32),
    scale: wp.float64,
    factor: wp.float64,
    per_light: wp.array2d(dtype=wp.vec3),
    shading: wp.array(dtype=wp.vec3),
    fixed: wp.array(dtype=vec3l),
):
    """Cell ``(z, y, x)``'s hard shading per light (float64 inside, rounded to float32 once;
    light positions in float64 so that the falloff is exact) and their combination: written to
    ``shading`` (``from_fixed(sum, factor)``), or, where ``fixed`` is not empty, the fixed-point
    sum added to ``fixed`` (a batch of lights; ``from_fixed`` once every batch is in).

    ``scale == 0`` (a scene of one light, where no sum can be reordered): ``shading`` is the
    light's value times ``factor``, rounded once, like ``per_light``."""
    c = (z * shape[1] + y) * shape[2] + x
    total = vec3l(wp.int64(0), wp.int64(0), wp.int64(0))
    plain = wp.vec3d(wp.float64(0.0))
    for l in range(light_positions.shape[0]):
        value = light_value(records[l, c], light_falloff[l], light_positions[l], wp.vec3d(light_radiance[l]), z, y, x)
        per_light[l, c] = wp.vec3(value)
        if scale > wp.float64(0.0):
            total += to_fixed(value, scale)
        else:
            plain += value
    if fixed.shape[0] > 0:
        fixed[c] = fixed[c] + total
    elif scale > wp.float64(0.0):
        shading[c] = from_fixed(total, factor)
    else:
        shading[c] = wp.vec3(plain * factor)


@wp.kernel(enable_backward=False)
def shade(
    records: wp.array2d(dtype=Any),
    shape: wp.vec3i,
    lo: wp.vec3i,
    box: wp.vec3i,
    light_positions: wp.array(dtype=wp.vec3d),
    light_radiance: wp.array(dtype=wp.vec3),
    light_falloff: wp.array(dtype=wp.int32),
    scale: wp.float64,
    factor: wp.float64,
    span: int,
    row0: int,
    per_light: wp.array2d(dtype=wp.vec3),
    shading: wp.array(dtype=wp.vec3),
    fixed: wp.array(dtype=vec3l),
):
    """Every light's hard shading and their combination in the box of cells from ``lo``, of
    ``box`` cells along each axis (the whole grid: ``lo = 0``, ``box = shape``), for the
    ``span`` cells of the box's row ``row0 + i`` (row ``z * box_y + y``, from the box's corner)
    from ``x = k * span`` (a launch over ``(box_z * box_y, ceil(box_x / span))``; ``row0`` lets
    CPU threads take slices of the rows). A whole row per thread keeps the CPU's per-thread cost
    small; one cell per thread suits a GPU.

    A scene of one light (``scale == 0``, ``shading`` written: the common case of a hard
    shadow) reads the light's constants once per row instead of once per cell: the same values
    as ``shade_cell``, in 0.4-0.6x the time on the CPU. An empty ``per_light`` there means "``shading`` is the
    per-light array too" (``warp_mas.propagate.launch_shade``): each value is stored once."""
    i, k = wp.tid()
    z = lo[0] + (row0 + i) / box[1]
    y = lo[1] + (row0 + i) % box[1]
    x0 = lo[2] + k * span
    x1 = wp.min(x0 + span, lo[2] + box[2])
    if light_positions.shape[0] == 1 and fixed.shape[0] == 0 and scale == wp.float64(0.0):
        code = light_falloff[0]
        position = light_positions[0]
        radiance = wp.vec3d(light_radiance[0])
        c0 = (z * shape[1] + y) * shape[2]
        for x in range(x0, x1):
            value = light_value(records[0, c0 + x], code, position, radiance, z, y, x)
            if per_light.shape[0] > 0:
                per_light[0, c0 + x] = wp.vec3(value)
            shading[c0 + x] = wp.vec3(value * factor)
    else:
        for x in range(x0, x1):
            shade_cell(records, shape, z, y, x, light_positions, light_radiance, light_falloff,
                       scale, factor, per_light, shading, fixed)


@wp.kernel(enable_backward=False)
def finish_fixed(fixed: wp.array(dtype=vec3l), factor: wp.float64, shading: wp.array(dtype=wp.vec3)):
    """The shading of fixed-point totals summed over batches of lights."""
    c = wp.tid()
    shading[c] = from_fixed(fixed[c], factor)


# Both record formats instantiated at import, so that no launch (from several CPU threads at
# once, warp_mas.threads) creates an overload of a generic kernel; launching the overload itself
# also skips Warp's type inference on every launch (``shade_kernel``).
SHADE_OVERLOADS = {records: wp.overload(shade, {"records": wp.array2d(dtype=records)}) for records in (vec4l, vec4d)}


def shade_kernel(records_dtype):
    """The ``shade`` overload for blackboard records of this dtype (``vec4l`` or ``vec4d``)."""
    return SHADE_OVERLOADS[records_dtype]
