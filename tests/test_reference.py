"""The pure-Python multi-agent reference (``warp_mas.reference``): hand-checked scenes, the
blackboard's implicit invocation, and agreement with the vectorised NumPy baseline."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from warp_mas.numpy_baseline import bresenham_blackboard
from warp_mas.rays import boundary_cells
from warp_mas.reference.geometry import boundary_cells as oracle_boundary_cells
from warp_mas.reference import (
    Blackboard,
    ControlAgent,
    EmptyAgent,
    LightAgent,
    ObjectAgent,
    OpaqueAgent,
    RayData,
    SemiOpaqueAgent,
    object_agent_for,
    reference_propagate,
)
from warp_mas.scene import PointLight, Scene


def white_light(position, **kwargs) -> PointLight:
    return PointLight(position=position, **kwargs)


def running_product(absorption: np.ndarray) -> np.ndarray:
    """Transmittance after each cell of a row, multiplied in float32 as the kernels do."""
    t = np.ones(3, np.float32)
    out = []
    for a in absorption.astype(np.float32):
        t = t * (np.float32(1) - a)
        out.append(t)
    return np.array(out)


# -- hand-checked scenes ----------------------------------------------------------------------


def test_row_records_the_running_product_of_transmittances():
    # A 1x5 row: every cell is a boundary cell, the ray toward cell k visits cells 0..k, so cell
    # j is visited by 5 - j rays, each with the running product of (1 - a) up to j.
    absorption = np.array([[[0.0, 0.0, 0.0], [0.5, 0.25, 0.1], [0.2, 0.2, 0.2],
                            [0.1, 0.6, 0.3], [0.3, 0.0, 0.9]]], np.float32)
    result = reference_propagate(Scene(absorption=absorption, lights=[white_light((0.5, 0.5))]))
    np.testing.assert_array_equal(result.ray_count[0, 0], [5, 4, 3, 2, 1])
    expected = running_product(absorption[0])
    np.testing.assert_allclose(result.transmittance_sum[0, 0], expected * np.array([5, 4, 3, 2, 1])[:, None],
                               rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(result.per_light[0, 0], expected, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(result.shading[0], expected, rtol=1e-6, atol=1e-7)
    assert result.steps == 5 + 4 + 3 + 2 + 1
    # Every record of a cell holds exactly the running product.
    for j in range(5):
        for ray in result.blackboard.records((0, 0, j)):
            np.testing.assert_array_equal(ray.color, expected[j])


def test_empty_3x3_with_light_in_the_centre():
    # Eight boundary cells, each one step from the centre: the centre sees all 8 rays.
    scene = Scene(absorption=np.zeros((3, 3, 3)), lights=[white_light((1.5, 1.5))])
    result = reference_propagate(scene)
    np.testing.assert_array_equal(result.ray_count[0], [[1, 1, 1], [1, 8, 1], [1, 1, 1]])
    assert result.steps == 16
    np.testing.assert_array_equal(result.shading, np.ones((3, 3, 3), np.float32))


def test_empty_3x3_with_light_in_a_corner():
    # Rays from (0, 0), worked out by hand with the "move when e > 0" rule:
    #   -> (0,0): (0,0)                 -> (0,1): (0,0) (0,1)         -> (0,2): (0,0) (0,1) (0,2)
    #   -> (1,0): (0,0) (1,0)           -> (1,2): (0,0) (0,1) (1,2)   -> (2,0): (0,0) (1,0) (2,0)
    #   -> (2,1): (0,0) (1,0) (2,1)     -> (2,2): (0,0) (1,1) (2,2)
    scene = Scene(absorption=np.zeros((3, 3, 3)), lights=[white_light((0.5, 0.5))])
    result = reference_propagate(scene)
    np.testing.assert_array_equal(result.ray_count[0], [[8, 3, 1], [3, 1, 1], [1, 1, 1]])
    assert result.steps == 20
    np.testing.assert_array_equal(result.shading, np.ones((3, 3, 3), np.float32))  # every cell lit


def test_opaque_cell_stops_rays_and_records_zero():
    absorption = np.zeros((1, 5, 3), np.float32)
    absorption[0, 2] = 1.0
    result = reference_propagate(Scene(absorption=absorption, lights=[white_light((0.5, 0.5))]))
    np.testing.assert_array_equal(result.ray_count[0, 0], [5, 4, 3, 0, 0])
    np.testing.assert_array_equal(result.transmittance_sum[0, 0, 2], [0, 0, 0])  # it records t = 0
    np.testing.assert_array_equal(result.shading[0, 2:], np.zeros((3, 3)))
    np.testing.assert_array_equal(result.shading[0, :2], np.ones((2, 3)))
    assert result.steps == 5 + 4 + 3


def test_opaque_centre_shadows_the_far_corner():
    absorption = np.zeros((3, 3, 3), np.float32)
    absorption[1, 1] = 1.0
    result = reference_propagate(Scene(absorption=absorption, lights=[white_light((0.5, 0.5))]))
    # Only the ray toward (2, 2) crosses (1, 1); it stops there.
    np.testing.assert_array_equal(result.ray_count[0], [[8, 3, 1], [3, 1, 1], [1, 1, 0]])
    np.testing.assert_array_equal(result.shading[1, 1], [0, 0, 0])
    np.testing.assert_array_equal(result.shading[2, 2], [0, 0, 0])
    assert result.steps == 19


def test_ray_with_one_channel_left_goes_on():
    # Opaque in red and green only: blue still travels, so the cells behind are reached.
    absorption = np.zeros((1, 4, 3), np.float32)
    absorption[0, 1] = (1.0, 1.0, 0.5)
    result = reference_propagate(Scene(absorption=absorption, lights=[white_light((0.5, 0.5))]))
    np.testing.assert_array_equal(result.ray_count[0, 0], [4, 3, 2, 1])
    np.testing.assert_allclose(result.shading[0, 3], [0, 0, 0.5])
    assert isinstance(ControlAgent(Scene(absorption=absorption, lights=[white_light((0.5, 0.5))])).object_agents[1],
                      SemiOpaqueAgent)


def test_empty_2x2x2_with_light_in_a_corner():
    # In 3D every cell of a 2x2x2 grid is on a face; each ray takes one step (n = 1).
    scene = Scene(absorption=np.zeros((2, 2, 2, 3)), lights=[white_light((0.5, 0.5, 0.5))])
    result = reference_propagate(scene)
    expected = np.ones((2, 2, 2), np.int64)
    expected[0, 0, 0] = 8
    np.testing.assert_array_equal(result.ray_count[0], expected)
    assert result.steps == 1 + 7 * 2
    np.testing.assert_array_equal(result.shading, np.ones((2, 2, 2, 3), np.float32))


# -- agents -----------------------------------------------------------------------------------


@pytest.mark.parametrize("absorption, kind", [
    ((0, 0, 0), EmptyAgent),
    ((1, 1, 1), OpaqueAgent),
    ((0.5, 0.5, 0.5), SemiOpaqueAgent),
    ((1, 1, 0), SemiOpaqueAgent),
    ((0, 0, 0.25), SemiOpaqueAgent),
])
def test_object_agent_is_chosen_from_absorption(absorption, kind):
    agent = object_agent_for((0, 1, 2), absorption)
    assert type(agent) is kind
    assert agent.position == (0, 1, 2)


def test_every_agent_kind_modulates_like_the_formula():
    ray = RayData.cast(0, 0, (0.5, 0.5, 0.5), (0, 0, 0), (0, 0, 3)).with_color((0.7, 0.3, 0.9))
    for absorption in [(0, 0, 0), (1, 1, 1), (0.25, 0.5, 0.125)]:
        agent = object_agent_for((0, 0, 0), absorption)
        expected = ray.color * (np.float32(1) - np.asarray(absorption, np.float32))
        np.testing.assert_array_equal(agent.modulate(ray).color, expected)
        assert agent.modulate(ray).color.dtype == np.float32


def test_light_agent_emits_one_ray_per_boundary_cell_into_its_own_zone():
    grid = (4, 5)
    blackboard = Blackboard(grid)
    spies = {}
    for position in np.ndindex(1, *grid):
        spies[position] = SpyAgent(position)
        blackboard.register(spies[position])
    light = LightAgent(position=(2.5, 1.5), color=(1, 1, 1), intensity=1.0, falloff="none", id=3)
    emitted = light.emit(blackboard, grid)
    ends = oracle_boundary_cells(grid)
    assert emitted == len(ends) == blackboard.active_rays
    blackboard.run()
    assert blackboard.active_rays == 0
    received = spies[(0, 2, 1)].received
    assert len(received) == len(ends)
    assert all(len(spy.received) == 0 for position, spy in spies.items() if position != (0, 2, 1))
    for k, ray in enumerate(received):
        assert ray.light_id == 3 and ray.ray_id == k and ray.cell == (0, 2, 1) and ray.step == 0
        assert ray.destination == tuple(ends[k])
        np.testing.assert_array_equal(ray.color, np.ones(3, np.float32))
        assert ray.color.dtype == np.float32
        towards = np.asarray(ends[k], float) + 0.5 - np.array([0.5, 2.5, 1.5])
        np.testing.assert_allclose(ray.direction, towards / np.linalg.norm(towards))
        assert ray.direction[0] == 0.0  # a 2D ray never moves along z


def test_bresenham_state_of_a_ray():
    ray = RayData.cast(0, 0, (0.5, 0.5, 0.5), (0, 0, 0), (0, 2, 5))
    assert ray.deltas == (0, 2, 5) and ray.signs == (0, 1, 1) and ray.n == 5
    assert ray.errors == (-5, -1, 5)
    cells = [ray.cell]
    while not ray.at_destination:
        ray = ray.advanced()
        cells.append(ray.cell)
    assert cells == [(0, 0, 0), (0, 0, 1), (0, 1, 2), (0, 1, 3), (0, 2, 4), (0, 2, 5)]
    assert ray.step == ray.n
    with pytest.raises(ValueError, match="already at its destination"):
        ray.advanced()
    back = RayData.cast(0, 0, (0.5, 2.5, 5.5), (0, 2, 5), (0, 0, 0))
    assert back.signs == (0, -1, -1)


# -- the blackboard ---------------------------------------------------------------------------


class SpyAgent(ObjectAgent):
    """An object agent that only remembers what it was told (and passes nothing on)."""

    def __init__(self, position):
        super().__init__(position, (0, 0, 0))
        self.received: list[RayData] = []

    def notify(self, blackboard, ray):
        self.received.append(ray)


def test_blackboard_notifies_only_the_registered_agent():
    blackboard = Blackboard((2, 3))
    spies = [SpyAgent(position) for position in np.ndindex(1, 2, 3)]
    for spy in spies:
        blackboard.register(spy)
    ray = RayData.cast(7, 0, (0.5, 1.5, 2.5), (0, 1, 2), (0, 0, 0))
    blackboard.write(ray)
    assert blackboard.active_rays == 1
    assert all(not spy.received for spy in spies)  # nothing happens before run: events queue up
    assert blackboard.run() == 1
    for spy in spies:
        assert spy.received == ([ray] if spy.position == (0, 1, 2) else [])
    assert blackboard.active_rays == 0


def test_blackboard_rejects_bad_zones_and_double_registration():
    blackboard = Blackboard((2, 2))
    blackboard.register(SpyAgent((0, 0, 0)))
    with pytest.raises(ValueError, match="already has a registered agent"):
        blackboard.register(SpyAgent((0, 0, 0)))
    with pytest.raises(ValueError, match="outside the blackboard"):
        blackboard.register(SpyAgent((0, 2, 0)))
    with pytest.raises(ValueError, match="no object agent is registered"):
        blackboard.write(RayData.cast(0, 0, (0.5, 1.5, 1.5), (0, 1, 1), (0, 0, 0)))
    with pytest.raises(ValueError, match="grid_shape"):
        Blackboard((2, 0))


def test_agents_write_back_to_their_own_zone_and_post_to_the_next():
    blackboard = Blackboard((1, 3))
    agents = [SemiOpaqueAgent((0, 0, x), (0.5, 0.5, 0.5)) for x in range(3)]
    for agent in agents:
        blackboard.register(agent)
    blackboard.write(RayData.cast(0, 0, (0.5, 0.5, 0.5), (0, 0, 0), (0, 0, 2)))
    assert blackboard.run() == 3
    for x, expected in enumerate([0.5, 0.25, 0.125]):
        (record,) = blackboard.records((0, 0, x))
        assert record.cell == (0, 0, x) and record.step == x
        np.testing.assert_array_equal(record.color, np.full(3, expected, np.float32))


def test_long_ray_runs_without_recursion():
    # 3000 cells in one ray: far beyond Python's default recursion limit of 1000.
    length = 3000
    blackboard = Blackboard((1, length))
    for x in range(length):
        blackboard.register(EmptyAgent((0, 0, x), (0, 0, 0)))
    blackboard.write(RayData.cast(0, 0, (0.5, 0.5, 0.5), (0, 0, 0), (0, 0, length - 1)))
    assert blackboard.run() == length
    assert blackboard.active_rays == 0
    assert len(blackboard.records((0, 0, length - 1))) == 1


def test_run_ends_with_no_active_ray_and_counts_every_visit():
    rng = np.random.default_rng(0)
    scene = Scene(absorption=rng.uniform(0, 1, (6, 7, 3)), lights=[white_light((2.2, 3.9)), white_light((5.5, 0.1))])
    result = reference_propagate(scene)
    assert result.blackboard.active_rays == 0
    assert result.steps == result.blackboard.dispatched == int(result.ray_count.sum())


# -- agreement with the NumPy baseline --------------------------------------------------------


def random_scene(rng: np.random.Generator, shape: tuple[int, ...], n_lights: int) -> Scene:
    kind = rng.integers(0, 4, shape)  # empty, opaque, semi-opaque, tinted with a zero channel
    absorption = np.zeros(shape + (3,), np.float32)
    absorption[kind == 1] = 1.0
    absorption[kind == 2] = rng.uniform(0, 1, (int((kind == 2).sum()), 3))
    tinted = rng.uniform(0, 1, (int((kind == 3).sum()), 3))
    tinted[:, rng.integers(0, 3)] = 0.0
    tinted[:, rng.integers(0, 3)] = 1.0
    absorption[kind == 3] = tinted
    lights = [white_light(tuple(rng.uniform(0, 1, len(shape)) * np.array(shape) * 0.999)) for _ in range(n_lights)]
    return Scene(absorption=absorption, lights=lights)


@pytest.mark.parametrize("seed, shape, n_lights", [
    (1, (5, 7), 1),
    (2, (8, 8), 3),
    (3, (1, 6), 2),
    (4, (6, 1), 1),
    (5, (9, 4), 2),
    (6, (3, 4, 5), 1),
    (7, (4, 4, 4), 2),
    (8, (1, 3, 3), 1),
    (9, (5, 2, 3), 3),
])
def test_agrees_with_numpy_baseline(seed, shape, n_lights):
    scene = random_scene(np.random.default_rng(seed), shape, n_lights)
    result = reference_propagate(scene)
    tsum, count, steps = bresenham_blackboard(scene.absorption, scene.light_positions, dtype=np.float32)
    np.testing.assert_array_equal(result.ray_count, count)
    np.testing.assert_allclose(result.transmittance_sum, tsum, rtol=1e-6, atol=1e-6)
    assert result.steps == steps
    assert result.shading.shape == shape + (3,) and result.shading.dtype == np.float32
    assert result.per_light.shape == (n_lights,) + shape + (3,) and result.per_light.dtype == np.float32


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), ndim=st.sampled_from([2, 3]), n_lights=st.integers(1, 2))
def test_agrees_with_numpy_baseline_property(seed, ndim, n_lights):
    rng = np.random.default_rng(seed)
    shape = tuple(int(n) for n in rng.integers(1, 7 if ndim == 2 else 5, ndim))
    scene = random_scene(rng, shape, n_lights)
    result = reference_propagate(scene)
    tsum, count, steps = bresenham_blackboard(scene.absorption, scene.light_positions, dtype=np.float32)
    np.testing.assert_array_equal(result.ray_count, count)
    np.testing.assert_allclose(result.transmittance_sum, tsum, rtol=1e-6, atol=1e-6)
    assert result.steps == steps


# -- shading summary --------------------------------------------------------------------------


def test_linear_in_intensity():
    rng = np.random.default_rng(11)
    absorption = rng.uniform(0, 1, (5, 6, 3))
    one = reference_propagate(Scene(absorption=absorption, lights=[white_light((2.5, 2.5))]))
    scaled = reference_propagate(Scene(absorption=absorption, lights=[white_light((2.5, 2.5), intensity=2.5)]))
    np.testing.assert_allclose(scaled.per_light, 2.5 * one.per_light, rtol=1e-6)
    np.testing.assert_array_equal(scaled.ray_count, one.ray_count)


def test_colour_scales_each_channel():
    absorption = np.full((4, 4, 3), 0.1, np.float32)
    white = reference_propagate(Scene(absorption=absorption, lights=[white_light((1.5, 1.5))]))
    tinted = reference_propagate(Scene(absorption=absorption, lights=[white_light((1.5, 1.5), color=(1.0, 0.5, 0.0))]))
    np.testing.assert_allclose(tinted.shading, white.shading * np.array([1.0, 0.5, 0.0], np.float32), rtol=1e-6)


def test_combine_mean_and_sum():
    rng = np.random.default_rng(12)
    absorption = rng.uniform(0, 1, (5, 5, 3))
    lights = [white_light((0.5, 0.5), color=(1, 0.2, 0.3)), white_light((4.5, 2.5), intensity=3.0)]
    mean = reference_propagate(Scene(absorption=absorption, lights=lights), combine="mean")
    total = reference_propagate(Scene(absorption=absorption, lights=lights), combine="sum")
    np.testing.assert_array_equal(mean.per_light, total.per_light)
    np.testing.assert_allclose(mean.shading, mean.per_light.mean(axis=0), rtol=1e-6)
    np.testing.assert_allclose(total.shading, total.per_light.sum(axis=0), rtol=1e-6)
    assert mean.combine == "mean" and total.combine == "sum"


@pytest.mark.parametrize("falloff, expected", [
    ("none", lambda r: np.ones_like(r)),
    ("inverse", lambda r: 1 / np.maximum(r, 0.5)),
    ("inverse_square", lambda r: 1 / np.maximum(r, 0.5) ** 2),
])
def test_falloff(falloff, expected):
    scene = Scene(absorption=np.zeros((4, 5, 3)), lights=[white_light((1.5, 1.5), falloff=falloff)])
    result = reference_propagate(scene)
    y, x = np.meshgrid(np.arange(4) + 0.5, np.arange(5) + 0.5, indexing="ij")
    r = np.hypot(y - 1.5, x - 1.5)
    lit = result.ray_count[0] > 0
    np.testing.assert_allclose(result.shading[..., 0][lit], expected(r)[lit], rtol=1e-6)
    np.testing.assert_array_equal(result.shading[~lit], 0)


@pytest.mark.parametrize("shape, position", [
    ((5, 5), (0.5, 0.5)), ((6, 9), (4.2, 1.7)), ((4, 4, 4), (1.5, 0.5, 3.2)),
])
def test_empty_grid_is_lit_everywhere(shape, position):
    # Rays toward every boundary cell cover every cell of an empty grid, at full brightness.
    result = reference_propagate(Scene(absorption=np.zeros(shape + (3,)), lights=[white_light(position)]))
    assert np.all(result.ray_count > 0)
    np.testing.assert_array_equal(result.shading, np.ones(shape + (3,), np.float32))


# -- arguments --------------------------------------------------------------------------------


def test_rejects_unknown_method_and_combine():
    scene = Scene(absorption=np.zeros((2, 2, 3)), lights=[white_light((0.5, 0.5))])
    with pytest.raises(ValueError, match="'exact'"):
        reference_propagate(scene, method="exact")
    with pytest.raises(ValueError, match="'median'"):
        reference_propagate(scene, combine="median")
    with pytest.raises(TypeError, match="Scene"):
        reference_propagate(np.zeros((2, 2, 3)))


def test_defaults_come_from_the_scene_render_table():
    lights = [white_light((0.5, 0.5)), white_light((1.5, 1.5))]
    scene = Scene(absorption=np.zeros((2, 2, 3)), lights=lights, render={"combine": "sum"})
    assert reference_propagate(scene).combine == "sum"
    assert reference_propagate(scene, combine="mean").combine == "mean"
    with pytest.raises(ValueError, match="'exact'"):
        reference_propagate(Scene(absorption=np.zeros((2, 2, 3)), lights=lights, render={"method": "exact"}))



@pytest.mark.parametrize("grid", [(1, 1), (4, 5), (1, 7), (3, 4, 5), (1, 4, 4), (6, 1, 2)])
def test_kernel_ray_targets_are_the_oracles_boundary_cells(grid):
    """``warp_mas.rays.boundary_cells`` (face by face, what the kernels use) holds exactly the
    cells the oracles' raster-order mask finds, each once."""
    ours = [tuple(c) for c in boundary_cells(grid)]
    assert len(ours) == len(set(ours))
    assert sorted(ours) == sorted(tuple(c) for c in oracle_boundary_cells(grid))
