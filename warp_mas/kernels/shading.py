"""Step 3 of the paper: reduce the blackboard to one value per cell.

Per light and cell, the mean transmittance of the rays (or sub-cell samples) recorded there,
times the light's ``intensity * color`` and distance falloff; then the lights are combined
(mean: the paper's soft-shadow composition; sum: irradiance). The blackboard holds fixed-point
sums, so the result does not depend on the order rays were deposited in.
"""

import warp as wp

from .bresenham import FIXED_SCALE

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
def mean_transmittance(tsum: wp.vec3l, count: int) -> wp.vec3d:
    """Mean of the recorded transmittances, in float64 (the shading is rounded once, at the end)."""
    if count == 0:
        return wp.vec3d(wp.float64(0.0))
    inv = wp.float64(1.0) / (wp.float64(FIXED_SCALE) * wp.float64(count))
    return wp.vec3d(wp.float64(tsum[0]) * inv, wp.float64(tsum[1]) * inv, wp.float64(tsum[2]) * inv)


@wp.func
def shade_cell(
    transmittance_sum: wp.array2d(dtype=wp.vec3l),
    ray_count: wp.array2d(dtype=wp.int32),
    shape: wp.vec3i,
    c: int,
    light_positions: wp.array(dtype=wp.vec3d),
    light_radiance: wp.array(dtype=wp.vec3),
    light_falloff: wp.array(dtype=wp.int32),
    combine_weight: float,
    per_light: wp.array2d(dtype=wp.vec3),
    shading: wp.array(dtype=wp.vec3),
):
    """Cell ``c``'s hard shading per light and their weighted sum (float64 inside, rounded to
    float32 once; light positions in float64 so that the falloff is exact)."""
    z = c / (shape[1] * shape[2])
    y = (c / shape[2]) % shape[1]
    x = c % shape[2]
    centre = wp.vec3d(wp.float64(z) + wp.float64(0.5), wp.float64(y) + wp.float64(0.5), wp.float64(x) + wp.float64(0.5))
    total = wp.vec3d(wp.float64(0.0))
    for l in range(light_positions.shape[0]):
        t = mean_transmittance(transmittance_sum[l, c], ray_count[l, c])
        f = falloff_factor(light_falloff[l], light_positions[l], centre)
        value = wp.cw_mul(wp.vec3d(light_radiance[l]), t) * f
        per_light[l, c] = wp.vec3(value)
        total += value
    shading[c] = wp.vec3(total * wp.float64(combine_weight))


@wp.kernel(enable_backward=False)
def shade(
    transmittance_sum: wp.array2d(dtype=wp.vec3l),
    ray_count: wp.array2d(dtype=wp.int32),
    shape: wp.vec3i,
    light_positions: wp.array(dtype=wp.vec3d),
    light_radiance: wp.array(dtype=wp.vec3),
    light_falloff: wp.array(dtype=wp.int32),
    combine_weight: float,
    per_light: wp.array2d(dtype=wp.vec3),
    shading: wp.array(dtype=wp.vec3),
):
    """Per cell: every light's hard shading and their combination."""
    shade_cell(transmittance_sum, ray_count, shape, wp.tid(), light_positions, light_radiance, light_falloff,
               combine_weight, per_light, shading)


@wp.kernel(enable_backward=False)
def accumulate(part: wp.array(dtype=wp.vec3), total: wp.array(dtype=wp.vec3)):
    """``total += part``: combines the shadings of batches of lights."""
    c = wp.tid()
    total[c] = total[c] + part[c]
