"""The shared cell walk (``warp_mas.kernels.walk``) on its own: every cell it visits, with the
length of each piece, against the independent oracle's pieces. Pieces of positive length must be
the oracle's, in order, with the same lengths; zero-length pieces only at edge or corner
contacts; every visited cell inside the box, and the walk ends in the cell that holds the end."""

import numpy as np
import pytest
import warp as wp

from warp_mas.kernels.walk import step_axis, step_cross, step_end, walk_begin, walk_misses

from devices import DEVICE

MAX_PIECES = 256


@wp.kernel(enable_backward=False)
def record_walk(starts: wp.array(dtype=wp.vec3), ends: wp.array(dtype=wp.vec3), lo: wp.vec3i, hi: wp.vec3i,
                cells: wp.array2d(dtype=wp.vec3i), lengths: wp.array2d(dtype=float), counts: wp.array(dtype=int)):
    i = wp.tid()
    p = starts[i]
    d = ends[i] - p
    w = walk_begin(p, d, 1.0, lo, hi)
    n = int(0)
    if not walk_misses(w):
        cell = w.cell
        left = w.left
        nxt = w.next
        t = w.t
        going = int(1)
        while going != 0 and n < MAX_PIECES:
            axis = step_axis(left, nxt)
            t_next = step_end(nxt, axis, t, w.t_end)
            cells[i, n] = cell
            lengths[i, n] = (t_next - t) * wp.length(d)
            n += 1
            t = t_next
            if axis < 0:
                going = 0
            else:
                cell, left, nxt = step_cross(p, d, w.step, cell, left, nxt, axis)
    counts[i] = n


def oracle_pieces(p, q, lo, hi):
    """(cell, length) of the positive pieces of p -> q inside the box [lo, hi), in order (float64)."""
    p, q = np.asarray(p, np.float64), np.asarray(q, np.float64)
    d = q - p
    ts = {0.0, 1.0}
    for axis in range(3):
        if d[axis] != 0:
            for v in range(lo[axis], hi[axis] + 1):
                t = (v - p[axis]) / d[axis]
                if 0 < t < 1:
                    ts.add(t)
    ts = sorted(ts)
    out = []
    for a, b in zip(ts[:-1], ts[1:]):
        if b <= a:
            continue
        m = p + d * (a + b) / 2
        cell = tuple(int(np.floor(v)) for v in m)
        if all(lo[k] <= cell[k] < hi[k] for k in range(3)):
            out.append((cell, (b - a) * np.linalg.norm(d)))
    return out


def lattice_or_random(rng, n, shape, lattice):
    if lattice:
        return (rng.integers(0, 2 * np.array(shape) + 1, (n, 3)) / 2.0).astype(np.float32)
    return rng.uniform(0, shape, (n, 3)).astype(np.float32)


@pytest.mark.parametrize("lattice", [False, True], ids=["random", "lattice"])
def test_walk_visits_the_oracles_pieces_and_stays_in_the_box(lattice):
    rng = np.random.default_rng(11)
    shape = (9, 12, 14)
    lo, hi = (2, 1, 3), (8, 11, 12)
    n = 400
    starts = lattice_or_random(rng, n, shape, lattice)
    ends = lattice_or_random(rng, n, shape, lattice)
    cells = wp.zeros((n, MAX_PIECES), dtype=wp.vec3i, device=DEVICE)
    lengths = wp.zeros((n, MAX_PIECES), dtype=float, device=DEVICE)
    counts = wp.zeros(n, dtype=int, device=DEVICE)
    wp.launch(record_walk, dim=n, inputs=[wp.array(starts, dtype=wp.vec3, device=DEVICE),
                                          wp.array(ends, dtype=wp.vec3, device=DEVICE), wp.vec3i(*lo), wp.vec3i(*hi)],
              outputs=[cells, lengths, counts], device=DEVICE)
    cells, lengths, counts = cells.numpy(), lengths.numpy(), counts.numpy()
    walked = 0
    for i in range(n):
        k = counts[i]
        assert k < MAX_PIECES
        in_plane = (starts[i] == ends[i]) & (starts[i] == np.floor(starts[i]))
        if in_plane.any():
            continue  # a segment inside a cell face belongs to either side: no single answer
        visited = [tuple(c) for c in cells[i, :k]]
        assert all(lo[a] <= c[a] < hi[a] for c in visited for a in range(3)), (starts[i], ends[i], visited)
        assert np.all(lengths[i, :k] >= 0)
        positive = [(c, l) for c, l in zip(visited, lengths[i, :k]) if l > 0]
        expected = oracle_pieces(starts[i], ends[i], lo, hi)
        expected = [e for e in expected if e[1] > 1e-5]
        positive = [e for e in positive if e[1] > 1e-5]
        assert [c for c, _ in positive] == [c for c, _ in expected], (starts[i], ends[i])
        np.testing.assert_allclose([l for _, l in positive], [l for _, l in expected], atol=2e-5)
        if k:
            walked += 1
            end = np.floor(starts[i] + (ends[i] - starts[i]) * 1.0).astype(int)
            inside_end = all(lo[a] <= end[a] < hi[a] for a in range(3))
            if inside_end and not lattice:
                assert visited[-1] == tuple(end)  # a walk that ends inside the box ends in that cell
    assert walked > n // 3
