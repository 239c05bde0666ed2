"""The brick distance field the exact march jumps with (``warp_mas.bricks``), against brute force."""

import itertools

import numpy as np
import pytest

from warp_mas.bricks import MAX_DISTANCE, brick_distance


def brute_distance(occupied: np.ndarray) -> np.ndarray:
    """Chebyshev distance from every brick to the nearest occupied one, by trying them all."""
    full = np.full(occupied.shape, MAX_DISTANCE, np.int64)
    marks = np.argwhere(occupied)
    for index in itertools.product(*[range(n) for n in occupied.shape]):
        if len(marks):
            full[index] = min(MAX_DISTANCE, int(np.abs(marks - np.array(index)).max(axis=1).min()))
    return full


@pytest.mark.parametrize("shape, density, seed", [((1, 9, 13), 0.05, 0), ((1, 20, 7), 0.01, 1), ((6, 5, 8), 0.04, 2),
                                                  ((4, 11, 3), 0.15, 3), ((1, 1, 30), 0.05, 4), ((7, 7, 7), 0.003, 5)])
def test_distance_is_the_chebyshev_distance_to_the_nearest_absorbing_brick(shape, density, seed):
    rng = np.random.default_rng(seed)
    occupied = rng.random(shape) < density
    occupied.flat[rng.integers(occupied.size)] = True
    got = brick_distance(occupied)
    assert got.dtype == np.uint8 and got.shape == shape
    np.testing.assert_array_equal(got, brute_distance(occupied))
    assert (got[occupied] == 0).all() and (got[~occupied] >= 1).all()


def test_no_absorbing_brick_and_every_brick_absorbing():
    assert (brick_distance(np.zeros((3, 4, 5), bool)) == MAX_DISTANCE).all()
    assert (brick_distance(np.ones((1, 4, 5), bool)) == 0).all()


def test_distances_stop_at_the_largest_byte():
    occupied = np.zeros((1, 1, 300), bool)
    occupied[0, 0, 0] = True
    got = brick_distance(occupied)
    assert got[0, 0, 254] == 254 and (got[0, 0, 255:] == MAX_DISTANCE).all()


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
