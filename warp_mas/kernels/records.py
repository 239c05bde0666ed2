"""One blackboard record per light and cell: ``(r, g, b, count)``.

Two formats, one per propagation method:

* **Fixed point** (``vec4l``, Bresenham): the first three int64 hold the sum of the
  transmittances recorded in the cell, times ``2**40``; the fourth the number of records (rays).
  Integers make the sums exact and order-independent: a ray can be taken back out exactly and
  every device gives the same result run after run. The price is a floor: each deposit is
  truncated to a multiple of ``2**-40`` (``FIXED_FLOOR``, 9.1e-13), and at most
  ``MAX_FIXED_RECORDS = (2**63 - 1) // 2**40 = 2**23 - 1`` deposits of ``T = 1`` fit in one
  int64 sum: the callers refuse scenes that could put more rays through one cell.
* **Floating point** (``vec4d``, exact): each (light, cell) entry is written once by one thread
  (a gather, no atomics), so the float64 sum of its samples' float32 transmittances keeps float32
  relative precision down to the smallest normal float32 (about ``1e-38``, optical depth 87).

Keeping the count beside the sums puts a whole deposit in one 32-byte slot (one cache line
touched per ray step). The shading kernels read either format through the overloads below.
"""

import warp as wp

#: A fixed-point record: ``(r, g, b, count)`` as int64.
vec4l = wp.types.vector(length=4, dtype=wp.int64)
#: A floating-point record: ``(r, g, b, count)`` as float64.
vec4d = wp.types.vector(length=4, dtype=wp.float64)

#: Fixed-point scale of the transmittance sums: 2**40.
FIXED_BITS = 40
FIXED_SCALE = wp.constant(float(2**FIXED_BITS))
#: The smallest transmittance a fixed-point deposit can hold (smaller ones read as 0).
FIXED_FLOOR = 2.0**-FIXED_BITS
#: Deposits of ``T = 1`` that one int64 fixed-point sum holds without wrapping.
MAX_FIXED_RECORDS = (2**63 - 1) // 2**FIXED_BITS


@wp.func
def to_record(t: wp.vec3) -> vec4l:
    """One ray's record: ``t * 2**40`` truncated to integers, and a count of one. Scaling a
    float32 by a power of two is exact, so this loses only what lies below 2**-40; the same
    ``t`` always gives the same integers, which is what exact removal needs."""
    return vec4l(wp.int64(t[0] * FIXED_SCALE), wp.int64(t[1] * FIXED_SCALE), wp.int64(t[2] * FIXED_SCALE), wp.int64(1))


@wp.func
def scaled_record(t: wp.vec3, scale: float, count: wp.int64) -> vec4l:
    """``to_record(t) * sign`` with ``scale = sign * 2**40`` and ``count = sign`` (sign +-1),
    without the integer multiplications: truncation is symmetric about zero and scaling a
    float32 by a power of two is exact, so the integers are the same."""
    return vec4l(wp.int64(t[0] * scale), wp.int64(t[1] * scale), wp.int64(t[2] * scale), count)


@wp.func
def float_record(t: wp.vec3) -> vec4d:
    """One sample's floating-point record: ``t`` in float64 and a count of one."""
    return vec4d(wp.float64(t[0]), wp.float64(t[1]), wp.float64(t[2]), wp.float64(1.0))


@wp.func
def record_count(rec: vec4l) -> int:
    return int(rec[3])


@wp.func
def record_count(rec: vec4d) -> int:
    return int(rec[3])


@wp.func
def record_sum(rec: vec4l) -> wp.vec3d:
    """The summed transmittance, in float64."""
    inv = wp.float64(1.0) / wp.float64(FIXED_SCALE)
    return wp.vec3d(wp.float64(rec[0]) * inv, wp.float64(rec[1]) * inv, wp.float64(rec[2]) * inv)


@wp.func
def record_sum(rec: vec4d) -> wp.vec3d:
    return wp.vec3d(rec[0], rec[1], rec[2])


@wp.func
def mean_transmittance(rec: vec4l) -> wp.vec3d:
    """Mean of the recorded transmittances, in float64; 0 where nothing was recorded."""
    if rec[3] == wp.int64(0):
        return wp.vec3d(wp.float64(0.0))
    return record_sum(rec) / wp.float64(rec[3])


@wp.func
def mean_transmittance(rec: vec4d) -> wp.vec3d:
    if rec[3] == wp.float64(0.0):
        return wp.vec3d(wp.float64(0.0))
    return record_sum(rec) / rec[3]
