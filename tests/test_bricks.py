"""The brick field the exact march jumps with (``warp_mas.bricks``), against brute force."""

import itertools

import numpy as np
import pytest

from warp_mas.bricks import forward_reach

#: The largest cube side the field stores (a power of two in a byte).
MAX_REACH = 128


def octant_signs(octant: int) -> tuple[int, int, int]:
    """The kernel's octant index (``kernels.exact.octant_base``): bit 4 set where z steps down,
    2 for y, 1 for x."""
    return (-1 if octant & 4 else 1, -1 if octant & 2 else 1, -1 if octant & 1 else 1)


def brute_reach(occupied: np.ndarray, signs) -> np.ndarray:
    """Per brick, the largest power of two k <= MAX_REACH whose cube of bricks b + sign * j,
    j in [0, k - 1]^3, holds no occupied brick inside the grid: every cube tried in full."""
    shape = np.array(occupied.shape)
    out = np.zeros(occupied.shape, np.int64)
    for index in itertools.product(*[range(n) for n in occupied.shape]):
        k = 1
        while k <= MAX_REACH:
            ranges = []
            for axis, sign in enumerate(signs):
                ends = sorted((index[axis], index[axis] + sign * (k - 1)))
                ranges.append(slice(max(ends[0], 0), min(ends[1], shape[axis] - 1) + 1))
            if occupied[tuple(ranges)].any():
                break
            out[index] = k
            if k >= shape.max():
                break
            k *= 2
    return out


@pytest.mark.parametrize("shape, density, seed", [((1, 9, 13), 0.05, 0), ((1, 20, 7), 0.01, 1), ((6, 5, 8), 0.04, 2),
                                                  ((4, 11, 3), 0.15, 3), ((1, 1, 30), 0.05, 4), ((7, 7, 7), 0.003, 5)])
def test_reach_is_the_largest_empty_cube_ahead(shape, density, seed):
    rng = np.random.default_rng(seed)
    occupied = rng.random(shape) < density
    occupied.flat[rng.integers(occupied.size)] = True
    got = forward_reach(occupied)
    assert got.dtype == np.uint8 and got.shape == (8,) + shape
    for octant in range(8):
        np.testing.assert_array_equal(got[octant], brute_reach(occupied, octant_signs(octant)), err_msg=f"octant {octant}")
    assert (got[:, occupied] == 0).all() and (got[:, ~occupied] >= 1).all()


def test_no_absorbing_brick_and_every_brick_absorbing():
    assert (forward_reach(np.zeros((3, 4, 5), bool)) == 8).all()  # 8 >= every extent: the whole grid
    assert (forward_reach(np.ones((1, 4, 5), bool)) == 0).all()


def test_reach_stops_at_the_largest_power_of_two_in_a_byte():
    occupied = np.zeros((1, 1, 300), bool)
    occupied[0, 0, 299] = True
    got = forward_reach(occupied)
    assert got[1, 0, 0, 0] == MAX_REACH and got[0, 0, 0, 0] == MAX_REACH  # 299 bricks of room ahead
    assert got[0, 0, 0, 298] == 1 and got[1, 0, 0, 298] == MAX_REACH  # ahead along +x: the absorber


@pytest.mark.parametrize("shape3", [(1, 45, 70), (37, 29, 45), (16, 32, 17), (1, 1, 5)])
@pytest.mark.parametrize("threads", [1, 3])
def test_brick_occupancy_matches_the_marking_kernel(shape3, threads, monkeypatch):
    """NumPy's occupancy (the CPU's) against ``mark_bricks`` (a GPU's), on sparse fields with
    absorbers in one channel only, on brick faces and in partial bricks at the grid's edge."""
    import warp as wp

    from warp_mas import threads as th
    from warp_mas.bricks import brick_occupancy
    from warp_mas.kernels.exact import brick_count, mark_bricks

    monkeypatch.setattr(th, "GRAIN", {kind: 1 for kind in th.GRAIN})  # split even these small fields
    rng = np.random.default_rng(sum(shape3))
    values = np.zeros(shape3 + (3,), np.float32)
    cells = rng.integers(0, np.array(shape3), size=(4, 3))
    for i, cell in enumerate(cells):
        values[tuple(cell)][i % 3] = 0.25
    values[tuple(np.array(shape3) - 1)][1] = 1e-30  # the last cell, a faint absorber
    flat = wp.array(values.reshape(-1, 3), dtype=wp.vec3, device="cpu")
    marked = wp.zeros(brick_count(shape3), dtype=wp.uint8, device="cpu")
    wp.launch(mark_bricks, dim=shape3, inputs=[flat, wp.vec3i(*shape3)], outputs=[marked], device="cpu")
    got = brick_occupancy(values.reshape(-1, 3), shape3, threads)
    np.testing.assert_array_equal(got.reshape(-1), marked.numpy() != 0)
    assert got.any()
