"""Gradients of the propagation (``warp_mas.gradients``) against float64 finite differences.

Oracles: the vectorised NumPy Bresenham (``numpy_baseline``) in float64 for ``method="bresenham"``,
the pure-NumPy exact-length traversal (``warp_mas.reference.exact``) for ``method="exact"``.
Errors are norm-based: ``|grad - fd| / |fd|`` over all the checked entries.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import warp as wp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import warp_mas as wm
from warp_mas.gradients import DifferentiablePropagation, absorption_array, shade_on_tape, vjp
from warp_mas.numpy_baseline import bresenham_blackboard
from warp_mas.reference.exact import ExactReference, exact_shading

from devices import DEVICE

TOL = 1e-3


# -- helpers ---------------------------------------------------------------------------------


def random_scene(rng, grid, n_lights=2, falloff="none", low=0.05, high=0.9, empty=0.3, box=None) -> wm.Scene:
    """Semi-opaque random absorption (some empty cells); lights anywhere inside the grid."""
    a = rng.uniform(low, high, tuple(grid) + (3,)).astype(np.float32)
    a[rng.random(tuple(grid)) < empty] = 0.0
    if box is not None:  # absorption only inside a sub-box: the exact walk is clipped to it
        keep = np.zeros(tuple(grid), bool)
        keep[box] = True
        a[~keep] = 0.0
    falloffs = [falloff] * n_lights if isinstance(falloff, str) else falloff
    lights = [wm.PointLight(position=tuple(float(rng.uniform(0.15, n - 0.15)) for n in grid),
                            color=tuple(float(c) for c in rng.uniform(0.2, 1.0, 3)),
                            intensity=float(rng.uniform(0.5, 2.0)), falloff=falloffs[k]) for k in range(n_lights)]
    return wm.Scene(absorption=a, lights=lights)


def falloff_at_centres(grid, positions, falloffs) -> np.ndarray:
    centres = np.stack(np.meshgrid(*[np.arange(n) + 0.5 for n in grid], indexing="ij"), axis=-1)
    out = []
    for p, code in zip(np.asarray(positions, np.float64), falloffs):
        r = np.maximum(np.linalg.norm(centres - p, axis=-1), 0.5)
        out.append({"none": np.ones_like(r), "inverse": 1.0 / r, "inverse_square": 1.0 / r ** 2}[code])
    return np.stack(out)


def bresenham_shading64(absorption, positions, intensity, color, falloffs, combine):
    """``(shading, per_light)`` of the Bresenham method in float64 from the NumPy baseline."""
    grid = absorption.shape[:-1]
    tsum, count, _ = bresenham_blackboard(absorption, positions, np.float64)
    mean = np.where(count[..., None] > 0, tsum / np.maximum(count, 1)[..., None], 0.0)
    f = falloff_at_centres(grid, positions, falloffs)
    radiance = np.asarray(color, np.float64) * np.asarray(intensity, np.float64)[:, None]
    per_light = radiance.reshape((len(radiance),) + (1,) * len(grid) + (3,)) * f[..., None] * mean
    weight = 1.0 / len(radiance) if combine == "mean" else 1.0
    return per_light.sum(axis=0) * weight, per_light


class Objective:
    """``L(absorption, intensity, color, position) = sum(G * shading) + sum(P * per_light)`` in
    float64 through the oracle of ``method``."""

    def __init__(self, scene, method, combine, G, P=None, samples=1):
        self.scene, self.method, self.combine, self.G, self.P, self.samples = scene, method, combine, G, P, samples
        self.a = scene.absorption.astype(np.float64)
        self.pos = np.array([l.position for l in scene.lights], np.float64)
        self.intensity = np.array([l.intensity for l in scene.lights], np.float64)
        self.color = np.array([l.color for l in scene.lights], np.float64)
        self.falloffs = [l.falloff for l in scene.lights]
        if method == "exact":
            self.ref = ExactReference(scene.shape, self.pos, samples)

    def __call__(self, a=None, intensity=None, color=None, pos=None) -> float:
        a = self.a if a is None else a
        intensity = self.intensity if intensity is None else intensity
        color = self.color if color is None else color
        if self.method == "bresenham":
            shading, per_light = bresenham_shading64(a, self.pos, intensity, color, self.falloffs, self.combine)
        else:
            ref = self.ref if pos is None else ExactReference(self.scene.shape, pos, self.samples)
            shading, per_light = ref.shade(a, intensity, color, self.falloffs, self.combine)
        value = float((self.G * shading).sum())
        if self.P is not None:
            value += float((self.P * per_light).sum())
        return value

    def fd(self, name, eps, entries=None):
        """Central differences of the input ``name`` at ``entries`` (all of them by default)."""
        base = {"a": self.a, "intensity": self.intensity, "color": self.color, "pos": self.pos}[name]
        entries = list(np.ndindex(base.shape)) if entries is None else entries
        out = []
        for idx in entries:
            up, down = base.copy(), base.copy()
            up[idx] += eps
            down[idx] -= eps
            out.append((self(**{name: up}) - self(**{name: down})) / (2 * eps))
        return np.array(out)


def rel_error(grad, fd) -> float:
    grad, fd = np.asarray(grad, np.float64).ravel(), np.asarray(fd, np.float64).ravel()
    return float(np.linalg.norm(grad - fd) / max(np.linalg.norm(fd), 1e-300))


def check_all(scene, method, combine, rng, per_light=False, samples=None, a_entries=None):
    grid = scene.shape
    G = rng.normal(size=grid + (3,))
    P = rng.normal(size=(len(scene.lights),) + grid + (3,)) if per_light else None
    out = vjp(scene, G, method, combine, samples=samples, device=DEVICE, per_light_cotangent=P)
    obj = Objective(scene, method, combine, G, P, samples or 1)
    # Bresenham is multilinear in each absorption (each cell once per ray): any eps is exact
    eps_a = 1e-3 if method == "bresenham" else 1e-6
    if a_entries is None:
        fd_a = obj.fd("a", eps_a)
        assert rel_error(out["absorption"], fd_a.reshape(out["absorption"].shape)) < TOL
    else:
        fd_a = obj.fd("a", eps_a, a_entries)
        assert rel_error([out["absorption"][e] for e in a_entries], fd_a) < TOL
    assert rel_error(out["intensity"], obj.fd("intensity", 1e-3)) < TOL
    assert rel_error(out["color"], obj.fd("color", 1e-3).reshape(-1, 3)) < TOL
    if method == "exact":
        fd_p = obj.fd("pos", 1e-6).reshape(obj.pos.shape)
        assert out["position"].shape == obj.pos.shape
        assert rel_error(out["position"], fd_p) < TOL
    else:
        assert "position" not in out
    return out


# -- forward consistency ----------------------------------------------------------------------


@pytest.mark.parametrize("grid", [(6, 9), (4, 5, 6)])
@pytest.mark.parametrize("method,samples", [("bresenham", 1), ("exact", 1), ("exact", 3)])
def test_engine_forward_equals_propagate(grid, method, samples):
    scene = random_scene(np.random.default_rng(3), grid, falloff=["inverse", "none"])
    engine = DifferentiablePropagation(scene, method, samples=samples, device=DEVICE)
    state = engine.forward(engine.absorption_array())
    result = wm.propagate(scene, method=method, samples=samples, device=DEVICE)
    np.testing.assert_array_equal(state.shading.numpy().reshape(result.shading.shape), result.shading)
    np.testing.assert_array_equal(state.per_light.numpy().reshape(result.per_light.shape), result.per_light)


@pytest.mark.parametrize("grid", [(9, 11), (5, 6, 7)])
def test_engine_bresenham_multiplies_by_factors_above_one(grid):
    """The engine takes any device absorption (no range check in an optimisation loop), so a
    cell's factor ``1 - a`` can exceed 1 in one channel and be exactly 1 in the others. The
    deposit's clear-cell shortcut must still multiply there: its records equal the NumPy
    baseline's float32 products (to the fixed-point floor)."""
    rng = np.random.default_rng(8)
    scene = random_scene(rng, grid)
    absorption = scene.absorption.copy()
    cells = rng.random(grid) < 0.3
    absorption[cells] = 0.0
    absorption[cells, int(rng.integers(3))] = -0.25  # factor 1.25 in one channel, 1 in two
    engine = DifferentiablePropagation(scene, "bresenham", device=DEVICE)
    state = engine.forward(engine.absorption_array(absorption))
    records = state.blackboard.records.numpy().reshape((len(scene.lights),) + grid + (4,))
    tsum, count, _ = bresenham_blackboard(absorption, scene.light_positions, np.float32)
    np.testing.assert_array_equal(records[..., 3], count)
    floor = count[..., None] * 2.0**-40  # each deposit truncated to a multiple of 2**-40
    assert np.all(np.abs(records[..., :3] / 2.0**40 - tsum) <= 1e-6 * np.abs(tsum) + floor)
    assert (tsum[count > 0] / count[count > 0][:, None]).max() > 1.0  # rays did gain in the factor-1.25 cells


@pytest.mark.parametrize("grid,samples", [((6, 7), 1), ((6, 7), 4), ((3, 4, 5), 2)])
def test_exact_reference_matches_the_kernel(grid, samples):
    scene = random_scene(np.random.default_rng(4), grid, falloff=["inverse_square", "none"])
    shading, per_light = exact_shading(scene.absorption, [l.position for l in scene.lights],
                                       scene.light_intensities, scene.light_colors,
                                       [l.falloff for l in scene.lights], "mean", samples)
    result = wm.propagate(scene, method="exact", samples=samples, device=DEVICE)
    np.testing.assert_allclose(result.shading, shading, rtol=2e-5, atol=1e-6)
    np.testing.assert_allclose(result.per_light, per_light, rtol=2e-5, atol=1e-6)


# -- finite differences -----------------------------------------------------------------------


@pytest.mark.parametrize("grid,combine,falloff,per_light,seed", [
    ((7, 9), "mean", "none", True, 10),
    ((6, 8), "sum", ["inverse", "inverse_square"], False, 11),
    ((4, 5, 6), "mean", "inverse_square", False, 12),
    ((5, 4, 3), "sum", "none", True, 13),
])
def test_bresenham_gradients_match_finite_differences(grid, combine, falloff, per_light, seed):
    rng = np.random.default_rng(seed)
    check_all(random_scene(rng, grid, falloff=falloff), "bresenham", combine, rng, per_light=per_light)


@pytest.mark.parametrize("grid,combine,falloff,samples,per_light,box,seed", [
    ((7, 9), "mean", "none", 1, False, None, 20),
    ((6, 8), "sum", ["inverse", "none"], 3, True, None, 21),
    ((9, 8), "mean", "inverse_square", 1, False, (slice(2, 6), slice(3, 7)), 22),
    ((4, 5, 6), "mean", "inverse", 1, True, None, 23),
    ((5, 5, 4), "sum", "none", 2, False, (slice(1, 4), slice(1, 3), slice(0, 3)), 24),
])
def test_exact_gradients_match_finite_differences(grid, combine, falloff, samples, per_light, box, seed):
    rng = np.random.default_rng(seed)
    scene = random_scene(rng, grid, falloff=falloff, box=box)
    check_all(scene, "exact", combine, rng, per_light=per_light, samples=samples)


@pytest.mark.parametrize("method", ["bresenham", "exact"])
def test_gradients_of_an_empty_grid(method):
    # no absorbing cell at all (the exact forward walks nothing): the gradient still says how
    # adding absorption anywhere would darken the shading
    rng = np.random.default_rng(25)
    scene = random_scene(rng, (5, 6), falloff="inverse", empty=1.0)
    assert not scene.absorption.any()
    out = check_all(scene, method, "mean", rng)
    assert np.all(out["absorption"] != 0.0)


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(ny=st.integers(2, 7), nx=st.integers(2, 7), n_lights=st.integers(1, 3),
       method=st.sampled_from(["bresenham", "exact"]), seed=st.integers(0, 2**31 - 1))
def test_random_2d_scenes_match_finite_differences(ny, nx, n_lights, method, seed):
    rng = np.random.default_rng(seed)
    scene = random_scene(rng, (ny, nx), n_lights=n_lights, falloff="inverse")
    entries = [tuple(int(v) for v in e) for e in np.argwhere(np.ones(scene.absorption.shape, bool))]
    pick = rng.choice(len(entries), size=min(24, len(entries)), replace=False)
    check_all(scene, method, "mean", rng, a_entries=[entries[i] for i in pick])


def test_bresenham_opaque_channel_takes_the_division_free_branch():
    # a == 1 in one channel only: the ray goes on (other channels), the deposits are multilinear
    # in a, so the two-sided finite difference through a = 1 is exact.
    rng = np.random.default_rng(30)
    scene = random_scene(rng, (7, 8), falloff="none", empty=0.0)
    a = scene.absorption.copy()
    a[2:5, 3, 0] = 1.0  # two opaque red cells on a ray: the second one gets 0 in red
    a[4, 6, 2] = 1.0
    scene = scene.replace(absorption=a)
    out = check_all(scene, "bresenham", "mean", rng)
    assert np.all(np.isfinite(out["absorption"]))


def test_bresenham_stop_at_an_opaque_cell_is_the_one_sided_derivative():
    # 1x5 row, light in cell 0, cell 2 opaque in every channel: the rays to cells 2, 3, 4 stop
    # there. Shading of cell 2 = t_1 * (1 - a_2), so with the traversal held fixed,
    # dL/da_2 = -G_2 * t_1; cells 3 and 4 are never reached and get exactly 0.
    a = np.array([[[0.2, 0.1, 0.0], [0.5, 0.25, 0.4], [1.0, 1.0, 1.0], [0.3, 0.3, 0.3], [0.1, 0.2, 0.3]]],
                 np.float32)
    scene = wm.Scene(absorption=a, lights=[wm.PointLight(position=(0.5, 0.5))])
    G = np.zeros((1, 5, 3))
    G[0, 2] = (1.0, 2.0, -1.0)
    G[0, 4] = (5.0, 5.0, 5.0)
    grad = vjp(scene, G, "bresenham", device=DEVICE)["absorption"]
    t1 = (1 - a[0, 0].astype(np.float64)) * (1 - a[0, 1])
    np.testing.assert_allclose(grad[0, 2], -G[0, 2] * t1, rtol=1e-6)
    assert np.all(grad[0, 3:] == 0.0)
    # cells before it: the usual formula -G_2 t_2 / (1 - a_k) = 0 here since t_2 = 0
    assert np.all(grad[0, :2] == 0.0)


def test_exact_opaque_cells_get_zero_gradient_and_the_rest_matches():
    rng = np.random.default_rng(31)
    scene = random_scene(rng, (7, 7), falloff="none")
    a = scene.absorption.copy()
    a[3, 1:4] = 1.0
    a[5, 5, 1] = 1.0
    scene = scene.replace(absorption=a)
    G = rng.normal(size=(7, 7, 3))
    out = vjp(scene, G, "exact", device=DEVICE)
    assert np.all(np.isfinite(out["absorption"]))
    assert np.all(out["absorption"][a == 1.0] == 0.0)
    obj = Objective(scene, "exact", "mean", G)
    entries = [tuple(int(v) for v in e) for e in np.argwhere(a < 1.0)]
    assert rel_error([out["absorption"][e] for e in entries], obj.fd("a", 1e-6, entries)) < TOL
    assert rel_error(out["position"], obj.fd("pos", 1e-6).reshape(obj.pos.shape)) < TOL


def test_cells_no_ray_crosses_get_exactly_zero():
    # Bresenham: an opaque wall stops every ray; nothing behind it is reached.
    a = np.full((8, 10, 3), 0.3, np.float32)
    a[:, 4] = 1.0
    scene = wm.Scene(absorption=a, lights=[wm.PointLight(position=(4.5, 1.5))])
    G = np.random.default_rng(32).normal(size=(8, 10, 3))
    grad = vjp(scene, G, "bresenham", device=DEVICE)["absorption"]
    assert np.all(grad[:, 5:] == 0.0)
    assert np.all(grad[:, :4] != 0.0)
    # Exact: with a cotangent on one cell only, just the cells its segment crosses get gradient.
    rng = np.random.default_rng(33)
    scene = random_scene(rng, (6, 8), n_lights=1, empty=0.0)
    G = np.zeros((6, 8, 3))
    G[4, 6] = (1.0, 0.5, 2.0)
    grad = vjp(scene, G, "exact", device=DEVICE)["absorption"]
    ref = ExactReference((6, 8), [scene.lights[0].position], 1)
    crossed = ref.lengths[0, 4 * 8 + 6, 0].reshape(6, 8) > 0
    assert np.all(grad[~crossed] == 0.0)
    assert np.all(grad[crossed] != 0.0)


# -- interface ----------------------------------------------------------------------------------


def test_cotangent_shape_is_validated():
    scene = random_scene(np.random.default_rng(40), (4, 5))
    with pytest.raises(ValueError, match=r"cotangent must have shape \(4, 5, 3\).*\(5, 4, 3\)"):
        vjp(scene, np.zeros((5, 4, 3)), device=DEVICE)
    with pytest.raises(ValueError, match=r"per_light_cotangent must have shape \(2, 4, 5, 3\)"):
        vjp(scene, np.zeros((4, 5, 3)), per_light_cotangent=np.zeros((4, 5, 3)), device=DEVICE)
    bad = np.zeros((4, 5, 3))
    bad[1, 2, 0] = np.nan
    with pytest.raises(ValueError, match="cotangent must be finite"):
        vjp(scene, bad, device=DEVICE)
    with pytest.raises(TypeError, match="cotangent"):
        vjp(scene, "zeros", device=DEVICE)
    with pytest.raises(ValueError, match="method"):
        vjp(scene, np.zeros((4, 5, 3)), method="magic", device=DEVICE)


def test_vjp_is_linear_in_the_cotangent_and_deterministic():
    rng = np.random.default_rng(41)
    scene = random_scene(rng, (5, 6, 4))
    G1, G2 = rng.normal(size=(2, 5, 6, 4, 3))
    for method in ("bresenham", "exact"):
        g1 = vjp(scene, G1, method, device=DEVICE)
        g2 = vjp(scene, G2, method, device=DEVICE)
        g12 = vjp(scene, G1 + 2 * G2, method, device=DEVICE)
        for key in g1:
            np.testing.assert_allclose(g12[key], g1[key] + 2 * g2[key], rtol=1e-4, atol=1e-5)
        again = vjp(scene, G1, method, device=DEVICE)
        if method == "bresenham":  # atomics of the exact scatter may add in any order on a GPU
            np.testing.assert_array_equal(again["absorption"], g1["absorption"])


# -- tape -------------------------------------------------------------------------------------


@wp.kernel
def squared_error(shading: wp.array(dtype=wp.vec3), target: wp.array(dtype=wp.vec3), loss: wp.array(dtype=float)):
    c = wp.tid()
    r = shading[c] - target[c]
    wp.atomic_add(loss, 0, wp.dot(r, r))


@pytest.mark.parametrize("method,grid", [("bresenham", (6, 7)), ("exact", (4, 5, 3))])
def test_tape_backward_fills_the_grad_arrays(method, grid):
    rng = np.random.default_rng(50)
    scene = random_scene(rng, grid, falloff="inverse")
    n = int(np.prod(grid))
    target_np = rng.uniform(0, 1, (n, 3)).astype(np.float32)
    a_wp = absorption_array(scene, device=DEVICE)
    intensity = wp.array(scene.light_intensities, dtype=float, device=DEVICE, requires_grad=True)
    color = wp.array(scene.light_colors, dtype=wp.vec3, device=DEVICE, requires_grad=True)
    target = wp.array(target_np, dtype=wp.vec3, device=DEVICE)
    loss = wp.zeros(1, dtype=float, device=DEVICE, requires_grad=True)
    tape = wp.Tape()
    with tape:
        shading = shade_on_tape(scene, a_wp, intensity, color, method=method, device=DEVICE)
        wp.launch(squared_error, dim=n, inputs=[shading, target], outputs=[loss], device=DEVICE)
    tape.backward(loss)
    s = shading.numpy()
    # radiance = float32 intensity * float32 colour on the device: one rounding from the scene's
    np.testing.assert_allclose(s, wm.propagate(scene, method=method, device=DEVICE).shading.reshape(n, 3),
                               rtol=1e-6, atol=1e-7)
    expected = vjp(scene, (2 * (s - target_np)).reshape(grid + (3,)), method, device=DEVICE)
    np.testing.assert_allclose(a_wp.grad.numpy().reshape(grid + (3,)), expected["absorption"], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(intensity.grad.numpy(), expected["intensity"], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(color.grad.numpy(), expected["color"], rtol=1e-5, atol=1e-6)
    tape.zero()
    assert not a_wp.grad.numpy().any() and not intensity.grad.numpy().any()


def test_tape_keeps_each_recorded_pass_and_ignores_later_writes():
    rng = np.random.default_rng(51)
    scene = random_scene(rng, (6, 6))
    other = scene.replace(absorption=np.clip(scene.absorption * 0.5 + 0.1, 0, 1))
    n = 36
    ones = wp.array(np.ones((n, 3), np.float32), dtype=wp.vec3, device=DEVICE)
    a1, a2 = absorption_array(scene, device=DEVICE), absorption_array(other, device=DEVICE)
    loss = wp.zeros(1, dtype=float, device=DEVICE, requires_grad=True)
    tape = wp.Tape()
    with tape:
        s1 = shade_on_tape(scene, a1, method="exact", device=DEVICE)
        s2 = shade_on_tape(scene, a2, method="exact", device=DEVICE)
        wp.launch(squared_error, dim=n, inputs=[s1, ones], outputs=[loss], device=DEVICE)
        wp.launch(squared_error, dim=n, inputs=[s2, ones], outputs=[loss], device=DEVICE)
    a1.fill_(0.9)  # written after recording: the recorded pass keeps its own copies
    tape.backward(loss)
    for arr, sc, s in ((a1, scene, s1), (a2, other, s2)):
        cot = 2 * (s.numpy() - 1.0)
        expected = vjp(sc, cot.reshape(6, 6, 3), "exact", device=DEVICE)["absorption"]
        np.testing.assert_allclose(arr.grad.numpy().reshape(6, 6, 3), expected, rtol=1e-5, atol=1e-6)


def test_shade_on_tape_validates_its_arrays():
    scene = random_scene(np.random.default_rng(52), (4, 4))
    with pytest.raises(TypeError, match="absorption must be a warp array"):
        shade_on_tape(scene, scene.absorption, device=DEVICE)
    wrong = wp.zeros(15, dtype=wp.vec3, device=DEVICE)
    with pytest.raises(ValueError, match=r"absorption must be a wp.vec3 array of shape \(16,\)"):
        shade_on_tape(scene, wrong, device=DEVICE)


# -- debug mode ---------------------------------------------------------------------------------


DEBUG_SCRIPT = textwrap.dedent("""
    import numpy as np, warp as wp
    wp.config.mode = "debug"
    wp.config.quiet = True
    import warp_mas as wm
    from warp_mas.gradients import vjp
    rng = np.random.default_rng(0)
    for grid in [(3, 4), (3, 2, 4)]:
        a = rng.uniform(0.05, 0.9, grid + (3,)).astype(np.float32)
        a[(0,) * len(grid)] = 1.0
        lights = [wm.PointLight(position=tuple(0.3 + 0.4 * n for n in grid), falloff="inverse"),
                  wm.PointLight(position=tuple(n - 0.2 for n in grid))]
        scene = wm.Scene(absorption=a, lights=lights)
        G = rng.normal(size=grid + (3,))
        for method, samples in (("bresenham", 1), ("exact", 1), ("exact", 2)):
            out = vjp(scene, G, method, samples=samples, device="cpu")
            assert all(np.all(np.isfinite(v)) for v in out.values())
    print("DEBUG-OK", wp.config.mode)
""")


def test_debug_mode_has_no_out_of_bounds_access():
    env = dict(os.environ)
    result = subprocess.run([sys.executable, "-c", DEBUG_SCRIPT], capture_output=True, text=True, env=env,
                            timeout=300)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-4000:]
    assert "DEBUG-OK debug" in result.stdout
    output = (result.stdout + result.stderr).lower()
    assert "assertion failed" not in output and "out of bounds" not in output
