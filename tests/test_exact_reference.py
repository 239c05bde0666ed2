"""``method="exact"`` against an independent float64 oracle (``tests/exact_oracle.py``) on
random 2D and 3D scenes larger than one 16^3 brick: opaque cells, colour-selective absorbers
(a = 0 in one channel), absorbers on brick faces, empty bricks the march jumps over, and lights
at random points and on the lattice (cell centres, corners, edges).

Per cell and channel: where the oracle's segment runs through an opaque cell for more than
1e-6 of a cell, the kernel must give exactly 0; where it runs through none (an edge or corner
contact is length 0), ``|tau_kernel - tau_oracle| <= 1e-4 + 2e-5 tau``. Between the two (a
piece shorter than 1e-6 in an opaque cell) float32 cannot decide; such cells must be rare, and
absent for lattice lights.
"""

import numpy as np
import pytest

import warp_mas as wm

from devices import DEVICE
from exact_oracle import transmittance_terms

BRICK = 16


def random_absorption(rng, shape, opaque_fraction=0.03):
    """Sparse absorbers in a few bricks (the others stay empty), some colour-selective, some
    opaque, cells on brick faces (index 15 / 16 mod 16), and one dense block."""
    a = np.zeros(tuple(shape) + (3,), np.float32)
    bricks = [range(0, n, BRICK) for n in shape]
    grids = np.meshgrid(*[np.arange(n) for n in shape], indexing="ij")
    brick_id = sum((g // BRICK) * (10 ** (2 * i)) for i, g in enumerate(grids))
    kept = rng.choice(np.unique(brick_id), size=max(1, int(np.unique(brick_id).size * 0.6)), replace=False)
    live = np.isin(brick_id, kept)
    semi = live & (rng.random(shape) < 0.08)
    a[semi] = rng.uniform(0.0, 0.5, (int(semi.sum()), 3))
    tinted = live & (rng.random(shape) < 0.03)
    colour = rng.uniform(0.2, 0.9, (int(tinted.sum()), 3))
    colour[np.arange(len(colour)), rng.integers(0, 3, len(colour))] = 0.0  # clear in one channel
    a[tinted] = colour
    face = np.zeros(shape, bool)
    for g in grids:
        face |= (g % BRICK == BRICK - 1) | (g % BRICK == 0)
    on_face = face & (rng.random(shape) < 0.04)
    a[on_face] = rng.uniform(0.1, 0.7, (int(on_face.sum()), 3))
    opaque = live & (rng.random(shape) < opaque_fraction)
    a[opaque] = 1.0
    filter_red = live & (rng.random(shape) < 0.01)  # opaque in one channel only
    a[filter_red] = (1.0, 0.0, 0.2)
    lo = [int(rng.integers(0, max(1, n - 8))) for n in shape]
    dense = tuple(slice(l, l + 8) for l in lo)  # a dense block: optical depths up to about 20
    a[dense] = np.where(rng.random(a[dense].shape[:-1] + (1,)) < 0.9, rng.uniform(0.5, 0.95, a[dense].shape), a[dense])
    return a


def lattice_lights(rng, shape, count):
    """Points on the lattice: cell centres (k + 0.5), corners (k) and edges (mixed), inside."""
    out = []
    for i in range(count):
        kind = i % 3
        coords = []
        for axis, n in enumerate(shape):
            k = int(rng.integers(1, n - 1))
            half = {0: True, 1: False, 2: axis == 0}[kind]
            coords.append(k + 0.5 if half else float(k))
        out.append(tuple(coords))
    return out


def random_lights(rng, shape, count):
    return [tuple(float(v) for v in rng.uniform(0.3, np.array(shape) - 0.3)) for _ in range(count)]


def compare(absorption, positions, rng, max_cells=6000):
    """Every light's kernel transmittance against the oracle on (a sample of) the cells;
    returns the number of undecidable (cell, channel) pairs."""
    grid = absorption.shape[:-1]
    lights = [wm.PointLight(position=p) for p in positions]
    result = wm.propagate(wm.Scene(absorption=absorption, lights=lights), method="exact", device=DEVICE)
    cells = np.stack(np.unravel_index(np.arange(int(np.prod(grid))), grid), axis=1)
    if len(cells) > max_cells:
        cells = cells[rng.choice(len(cells), max_cells, replace=False)]
    undecided = 0
    for l, p in enumerate(positions):
        tau, opaque_length = transmittance_terms(absorption, p, cells)
        t = result.per_light[l][tuple(cells.T)].astype(np.float64)
        dark = opaque_length > 1e-6
        clear = opaque_length == 0.0
        undecided += int((~dark & ~clear).sum())
        assert np.all(t[dark] == 0.0), f"light {p}: light leaks through opaque cells at {cells[np.any(dark & (t != 0), 1)][:5]}"
        deep = clear & (tau > 80.0)
        assert np.all(t[deep] < 1e-34)
        check = clear & (tau <= 80.0)
        assert np.all(t[check] > 0.0), (f"light {p}: blackened where no opaque cell is crossed, at "
                                        f"{cells[np.any(check & (t == 0), 1)][:5]}")
        with np.errstate(divide="ignore"):
            tau_kernel = -np.log(t)
        err = np.abs(tau_kernel - tau)[check]
        bound = 1e-4 + 2e-5 * tau[check]
        worst = np.argmax(err - bound) if err.size else 0
        assert np.all(err <= bound), f"light {p}: |dtau| {err[worst]:.3g} > {bound[worst]:.3g} (tau {tau[check][worst]:.4g})"
    return undecided


@pytest.mark.parametrize("seed, shape", [(1, (70, 90)), (2, (33, 130)), (3, (48, 48, 48)), (4, (20, 37, 45))])
def test_exact_mode_matches_independent_oracle_at_random_lights(seed, shape):
    rng = np.random.default_rng(seed)
    absorption = random_absorption(rng, shape)
    undecided = compare(absorption, random_lights(rng, shape, 3), rng)
    assert undecided <= 3 * 6000 * 3 * 1e-3


@pytest.mark.parametrize("seed, shape", [(5, (64, 80)), (6, (48, 48, 48)), (7, (17, 33, 40))])
def test_exact_mode_matches_independent_oracle_at_lattice_lights(seed, shape):
    """Lights on cell centres, corners and edges: segments through cell edges and corners touch
    opaque cells with length exactly 0, which must leave them lit."""
    rng = np.random.default_rng(seed)
    absorption = random_absorption(rng, shape)
    assert compare(absorption, lattice_lights(rng, shape, 6), rng) == 0


def test_deep_shadows_keep_float32_precision_down_to_1e_30():
    """A row of semi-opaque cells up to optical depth 69 (T = 1e-30): exact mode keeps the
    transmittance in floating point, no 2**-40 floor."""
    n = 40
    a = np.zeros((1, n, 3), np.float32)
    a[0, 1:] = np.float32(1.0 - np.exp(-69.0 / (n - 1.5)))
    result = wm.propagate(wm.Scene(absorption=a, lights=[wm.PointLight(position=(0.5, 0.5))]), method="exact",
                          device=DEVICE)
    tau, _ = transmittance_terms(a, (0.5, 0.5), np.array([[0, j] for j in range(n)]))
    t = result.shading[0].astype(np.float64)
    assert tau[-1, 0] == pytest.approx(69.0, rel=1e-4)
    np.testing.assert_allclose(t, np.exp(-tau), rtol=2e-4)
    assert t[-1, 0] == pytest.approx(1e-30, rel=1e-3)


def test_deep_shadow_with_a_bright_light_is_not_truncated():
    """intensity 1e12 behind optical depth 31 shades about 0.03 (fixed point read it as 0)."""
    a = np.zeros((1, 12, 3), np.float32)
    a[0, 1:11] = np.float32(1.0 - np.exp(-3.1))
    result = wm.propagate(wm.Scene(absorption=a, lights=[wm.PointLight(position=(0.5, 0.5), intensity=1e12)]),
                          method="exact", device=DEVICE)
    tau, _ = transmittance_terms(a, (0.5, 0.5), np.array([[0, 11]]))
    assert result.shading[0, 11, 0] == pytest.approx(1e12 * np.exp(-tau[0, 0]), rel=1e-4)
    assert result.shading[0, 11, 0] > 0.02


def test_corner_contact_with_an_opaque_cell_does_not_depend_on_far_specks():
    """The issue's reproducer: the segment (3.5, 3.5) -> (9.5, 5.5) passes exactly through the
    corner (8, 5) of the opaque cell (7, 5); specks of absorption elsewhere move the start of the
    walk, and must not black the cell out."""
    g = np.zeros((11, 7, 3), np.float32)
    g[7, 5] = 1.0

    def shade(g):
        scene = wm.Scene(absorption=g, lights=[wm.PointLight(position=(3.5, 3.5))])
        return wm.propagate(scene, method="exact", device=DEVICE).shading[9, 5]

    np.testing.assert_array_equal(shade(g), [1, 1, 1])
    g[0, 0, 1] = g[10, 6, 1] = 1e-3
    np.testing.assert_allclose(shade(g), [1, 1, 1], rtol=1e-6)


def test_paper_fig12_has_no_black_specks_in_the_lit_region():
    """The bundled scene around cell [214, 90] (black while its neighbours were lit)."""
    scene = wm.load_scene("scenes/paper_fig12_opaque.toml")
    result = wm.propagate(scene, method="exact", device=DEVICE)
    window = np.stack(np.meshgrid(np.arange(200, 232), np.arange(76, 108), indexing="ij"), -1).reshape(-1, 2)
    light = scene.lights[0].position
    tau, opaque_length = transmittance_terms(scene.absorption, light, window)
    t = result.per_light[0][tuple(window.T)]
    clear = opaque_length == 0.0
    assert clear[np.all(window == (214, 90), axis=1)].all()
    np.testing.assert_allclose(t[clear], np.exp(-tau[clear]), rtol=1e-5)
    assert np.all(t[opaque_length > 1e-6] == 0.0)
