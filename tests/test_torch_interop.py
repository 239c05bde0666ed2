"""``warp_mas.torch_interop``: a ``torch.autograd.Function`` over the hand-written backward."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

import warp_mas as wm  # noqa: E402
from warp_mas.gradients import DifferentiablePropagation, vjp  # noqa: E402
from warp_mas.torch_interop import propagate_torch  # noqa: E402

from devices import DEVICE


def make_scene(rng, grid):
    a = rng.uniform(0.05, 0.9, grid + (3,)).astype(np.float32)
    lights = [wm.PointLight(position=tuple(0.3 + 0.5 * n for n in grid), falloff="inverse"),
              wm.PointLight(position=tuple(n - 0.4 for n in grid), color=(1.0, 0.5, 0.25), intensity=2.0)]
    return wm.Scene(absorption=a, lights=lights)


@pytest.mark.parametrize("method,grid", [("bresenham", (6, 7)), ("exact", (6, 7)), ("exact", (3, 4, 5)),
                                         ("bresenham", (3, 4, 5))])
def test_autograd_matches_vjp(method, grid):
    rng = np.random.default_rng(1)
    scene = make_scene(rng, grid)
    a = torch.tensor(scene.absorption, requires_grad=True)
    intensity = torch.tensor(scene.light_intensities, requires_grad=True)
    color = torch.tensor(scene.light_colors, requires_grad=True)
    shading, per_light = propagate_torch(a, scene, method=method, intensity=intensity, color=color, per_light=True)
    assert shading.shape == grid + (3,) and per_light.shape == (2,) + grid + (3,)
    G = torch.tensor(rng.normal(size=shading.shape), dtype=torch.float32)
    P = torch.tensor(rng.normal(size=per_light.shape), dtype=torch.float32)
    ((shading * G).sum() + (per_light * P).sum()).backward()
    expected = vjp(scene, G.numpy(), method, device=DEVICE, per_light_cotangent=P.numpy())
    np.testing.assert_allclose(a.grad.numpy(), expected["absorption"], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(intensity.grad.numpy(), expected["intensity"], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(color.grad.numpy(), expected["color"], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(shading.detach().numpy(), wm.propagate(scene, method=method, device=DEVICE).shading,
                               rtol=1e-6, atol=1e-7)


def test_shading_only_and_a_chain_of_torch_ops():
    rng = np.random.default_rng(2)
    scene = make_scene(rng, (5, 6))
    logits = torch.zeros((5, 6, 3), requires_grad=True)
    a = torch.sigmoid(logits)  # non-leaf, float32: crosses without a copy
    shading = propagate_torch(a, scene, method="exact")
    loss = (shading ** 2).mean()
    loss.backward()
    cot = (2 * shading.detach().numpy() / shading.numel())
    expected = vjp(scene.replace(absorption=a.detach().numpy()), cot, "exact", device=DEVICE)["absorption"]
    sig = a.detach().numpy()
    np.testing.assert_allclose(logits.grad.numpy(), expected * sig * (1 - sig), rtol=1e-5, atol=1e-8)
    np.testing.assert_array_equal(shading.detach().numpy(),
                                  wm.propagate(scene.replace(absorption=sig), method="exact", device=DEVICE).shading)


def test_float64_input_and_a_reused_engine():
    rng = np.random.default_rng(3)
    scene = make_scene(rng, (4, 5))
    engine = DifferentiablePropagation(scene, "bresenham", device=DEVICE)
    a = torch.tensor(scene.absorption.astype(np.float64), requires_grad=True)
    for _ in range(2):
        a.grad = None
        propagate_torch(a, engine).sum().backward()
        assert a.grad.dtype == torch.float64
        expected = vjp(scene, np.ones((4, 5, 3)), "bresenham", device=DEVICE)["absorption"]
        np.testing.assert_allclose(a.grad.numpy(), expected, rtol=1e-6)


def test_torch_gradcheck():
    # float64 input, float32 kernels: Bresenham is multilinear in each a, so a large eps is exact
    # and the float32 rounding of the forward stays far below the tolerances
    rng = np.random.default_rng(4)
    scene = make_scene(rng, (3, 4))
    a = torch.tensor(scene.absorption.astype(np.float64), requires_grad=True)
    assert torch.autograd.gradcheck(lambda x: propagate_torch(x, scene, method="bresenham"), (a,),
                                    eps=1e-2, atol=1e-3, rtol=1e-2)


def test_inputs_are_validated():
    scene = make_scene(np.random.default_rng(5), (4, 5))
    with pytest.raises(TypeError, match="torch.Tensor"):
        propagate_torch(scene.absorption, scene)
    with pytest.raises(ValueError, match=r"absorption must have shape \(4, 5, 3\)"):
        propagate_torch(torch.zeros((5, 4, 3)), scene)
    with pytest.raises(ValueError, match=r"intensity must have shape \(2,\)"):
        propagate_torch(torch.zeros((4, 5, 3)), scene, intensity=torch.ones(3))
    engine = DifferentiablePropagation(scene, device=DEVICE)
    with pytest.raises(ValueError, match="leave them unset"):
        propagate_torch(torch.zeros((4, 5, 3)), engine, method="exact")
