"""One blackboard record per light and cell: four fixed-point integers, ``(r, g, b, count)``.

The first three hold the sum of the transmittances recorded in the cell, times ``2**40``; the
fourth the number of records (rays, or sub-cell samples in exact mode). Keeping the count
beside the sums puts a whole deposit in one 32-byte slot (one cache line touched per ray step),
and integers make the sums exact and order-independent: a ray can be taken back out exactly
and every device gives the same result run after run.
"""

import warp as wp

#: A record: ``(r, g, b, count)`` as int64.
vec4l = wp.types.vector(length=4, dtype=wp.int64)

#: Fixed-point scale of the transmittance sums: 2**40.
FIXED_SCALE = wp.constant(1099511627776.0)


@wp.func
def to_record(t: wp.vec3) -> vec4l:
    """One ray's record: ``t * 2**40`` truncated to integers, and a count of one. Scaling a
    float32 by a power of two is exact, so this loses only what lies below 2**-40; the same
    ``t`` always gives the same integers, which is what exact removal needs."""
    return vec4l(wp.int64(t[0] * FIXED_SCALE), wp.int64(t[1] * FIXED_SCALE), wp.int64(t[2] * FIXED_SCALE), wp.int64(1))


@wp.func
def record_count(rec: vec4l) -> int:
    return int(rec[3])


@wp.func
def record_sum(rec: vec4l) -> wp.vec3d:
    """The summed transmittance, in float64."""
    inv = wp.float64(1.0) / wp.float64(FIXED_SCALE)
    return wp.vec3d(wp.float64(rec[0]) * inv, wp.float64(rec[1]) * inv, wp.float64(rec[2]) * inv)


@wp.func
def mean_transmittance(rec: vec4l) -> wp.vec3d:
    """Mean of the recorded transmittances, in float64; 0 where nothing was recorded."""
    if rec[3] == wp.int64(0):
        return wp.vec3d(wp.float64(0.0))
    return record_sum(rec) / wp.float64(rec[3])
