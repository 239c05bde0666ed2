"""Step 3 of the paper: reduce the blackboard to one value per cell.

Per light and cell, the mean transmittance of the rays (or sub-cell samples) recorded there,
times the light's ``intensity * color`` and distance falloff; then the lights are combined
(mean: the paper's soft-shadow composition; sum: irradiance). The blackboard holds fixed-point
sums, so the result does not depend on the order rays were deposited in.
"""

from typing import Any

import warp as wp

from .records import mean_transmittance, vec4l


def row_span(device, nx: int) -> int:
    """Cells per thread along x for the shading launch: a row on the CPU, one on a GPU."""
    return nx if device.is_cpu else 1

FALLOFF_CODES = {"none": 0, "inverse": 1, "inverse_square": 2}

#: Distances below half a cell are clamped so that the light's own cell stays finite.
MIN_DISTANCE = wp.constant(0.5)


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
def shade_cell(
    records: wp.array2d(dtype=Any),
    shape: wp.vec3i,
    z: int,
    y: int,
    x: int,
    light_positions: wp.array(dtype=wp.vec3d),
    light_radiance: wp.array(dtype=wp.vec3),
    light_falloff: wp.array(dtype=wp.int32),
    combine_weight: float,
    per_light: wp.array2d(dtype=wp.vec3),
    shading: wp.array(dtype=wp.vec3),
):
    """Cell ``(z, y, x)``'s hard shading per light and their weighted sum (float64 inside,
    rounded to float32 once; light positions in float64 so that the falloff is exact)."""
    c = (z * shape[1] + y) * shape[2] + x
    centre = wp.vec3d(wp.float64(z) + wp.float64(0.5), wp.float64(y) + wp.float64(0.5), wp.float64(x) + wp.float64(0.5))
    total = wp.vec3d(wp.float64(0.0))
    for l in range(light_positions.shape[0]):
        t = mean_transmittance(records[l, c])
        f = falloff_factor(light_falloff[l], light_positions[l], centre)
        value = wp.cw_mul(wp.vec3d(light_radiance[l]), t) * f
        per_light[l, c] = wp.vec3(value)
        total += value
    shading[c] = wp.vec3(total * wp.float64(combine_weight))


@wp.kernel(enable_backward=False)
def shade(
    records: wp.array2d(dtype=Any),
    shape: wp.vec3i,
    light_positions: wp.array(dtype=wp.vec3d),
    light_radiance: wp.array(dtype=wp.vec3),
    light_falloff: wp.array(dtype=wp.int32),
    combine_weight: float,
    span: int,
    per_light: wp.array2d(dtype=wp.vec3),
    shading: wp.array(dtype=wp.vec3),
):
    """Every light's hard shading and their combination, for the ``span`` cells of row
    ``(z, y)`` from ``x = k * span`` (a launch over ``(nz, ny, ceil(nx / span))``). A whole row
    per thread keeps the CPU's per-thread cost small; one cell per thread suits a GPU."""
    z, y, k = wp.tid()
    for x in range(k * span, wp.min((k + 1) * span, shape[2])):
        shade_cell(records, shape, z, y, x, light_positions, light_radiance, light_falloff,
                   combine_weight, per_light, shading)


@wp.kernel(enable_backward=False)
def accumulate(part: wp.array(dtype=wp.vec3), total: wp.array(dtype=wp.vec3)):
    """``total += part``: combines the shadings of batches of lights."""
    c = wp.tid()
    total[c] = total[c] + part[c]
