"""Diffuse interreflection: energy in a closed box, limits, transport against a pure-NumPy
oracle, the floor closed form, flatland, and input validation."""

import numpy as np
import pytest

import warp_mas as wm
from tests.devices import DEVICE
from warp_mas import interreflection as ir


def closed_box(n, rho, ndim=3):
    """An ``n``-cell grid whose outer layer is opaque with albedo ``rho``: a room of ``n - 2``."""
    shape = (n,) * ndim
    a = np.ones(shape + (3,), np.float32)
    a[(slice(1, -1),) * ndim] = 0.0
    return a, np.full(shape + (3,), rho, np.float32)


def box_light(n, ndim=3, intensity=2.0):
    pos = (n / 2 + 0.13, n / 2 - 0.21, n / 2 + 0.07)[:ndim]
    return wm.PointLight(position=pos, intensity=intensity, falloff="inverse_square" if ndim == 3 else "inverse")


def total_power(result):
    """Irradiance times area (1 per face) over every surface face, float64, red channel."""
    return result.surface_irradiance.astype(np.float64)[..., 0].sum()


def test_closed_box_direct_energy_face_centres():
    # a 24^3 room (26^3 grid with one-cell walls): the face-centre sum of I cos / r^2 is 4 pi I
    # (the midpoint rule is 0.043% off here; a 24^3 grid, a 22^3 room, gives 0.051%)
    a, rho = closed_box(26, 0.5)
    result = wm.propagate(wm.Scene(a, [box_light(26)], albedo=rho), method="exact", device=DEVICE)
    assert abs(total_power(result) / (4 * np.pi * 2.0) - 1) < 5e-4


@pytest.mark.parametrize("bounces", [1, 3])
def test_closed_box_energy_with_bounces(bounces):
    # every face of a closed box sees the others: the walls receive 4 pi I (1 + rho + ... + rho^N).
    # Tolerance 1% of the total: the direct face-centre error (0.13% at this 14^3 room) is
    # carried into every bounce, the one-radiance-per-face model does not conserve energy
    # exactly (point receiver, area source: measured 0.5% of the reflected part with every
    # face on its own), and the face tree's far-field clusters add about 1% of the reflected
    # part at theta = 0.3; with rho = 0.5 the reflected part is at most half the total.
    n, rho = 16, 0.5
    a, albedo = closed_box(n, rho)
    result = wm.propagate(wm.Scene(a, [box_light(n)], albedo=albedo), method="exact", bounces=bounces,
                          device=DEVICE)
    expected = 4 * np.pi * 2.0 * (1 - rho ** (bounces + 1)) / (1 - rho)
    assert abs(total_power(result) / expected - 1) < 0.01
    direct = 4 * np.pi * 2.0
    assert total_power(result) > direct * (1 + 0.9 * rho)  # the bounces really add light


def test_flatland_closed_box_energy():
    # 2D: a point light of intensity I sends 2 pi I through any closed curve (flatland, 1/r)
    n, rho = 40, 0.6
    a, albedo = closed_box(n, rho, ndim=2)
    scene = wm.Scene(a, [box_light(n, ndim=2)], albedo=albedo)
    direct = wm.propagate(scene, method="exact", device=DEVICE)
    assert abs(total_power(direct) / (2 * np.pi * 2.0) - 1) < 1e-3
    result = wm.propagate(scene, method="exact", bounces=2, device=DEVICE)
    assert result.surface_irradiance.shape == (4, n, n, 3)
    expected = 2 * np.pi * 2.0 * (1 + rho + rho ** 2)
    assert abs(total_power(result) / expected - 1) < 0.01


def small_room(semi=True):
    """A 12 x 14 x 16 room: coloured walls, a block, optionally a semi-opaque tinted slab."""
    a = np.zeros((12, 14, 16, 3), np.float32)
    al = np.zeros_like(a)
    a[0], al[0] = 1, (0.7, 0.7, 0.7)                 # floor
    a[:, :, 0], al[:, :, 0] = 1, (0.6, 0.1, 0.1)     # red wall
    a[:, :, -1], al[:, :, -1] = 1, (0.1, 0.6, 0.1)   # green wall
    a[:, -1], al[:, -1] = 1, (0.5, 0.5, 0.5)         # back wall
    a[1:5, 4:8, 5:9], al[1:5, 4:8, 5:9] = 1, (0.8, 0.8, 0.8)   # a block
    if semi:
        a[6:8, 2:12, 9:12] = (0.3, 0.1, 0.6)
    light = wm.PointLight(position=(9.5, 6.3, 8.1), intensity=50.0, falloff="inverse_square")
    return wm.Scene(a, [light], albedo=al)


def test_albedo_zero_or_no_bounces_is_direct_exactly():
    scene = small_room()
    plain = wm.propagate(scene, method="exact", device=DEVICE)
    zero = wm.propagate(scene, method="exact", bounces=0, device=DEVICE)
    np.testing.assert_array_equal(zero.shading, plain.shading)
    dark = wm.propagate(scene.replace(albedo=np.zeros_like(scene.albedo)), method="exact", bounces=2, device=DEVICE)
    np.testing.assert_array_equal(dark.shading, plain.shading)
    np.testing.assert_array_equal(dark.surface_irradiance, plain.surface_irradiance)
    no_albedo = wm.propagate(scene.replace(albedo=None), method="exact", bounces=1, device=DEVICE)
    np.testing.assert_array_equal(no_albedo.shading, plain.shading)


def test_one_bounce_is_linear_in_albedo():
    scene = small_room()
    half = wm.propagate(scene.replace(albedo=scene.albedo * 0.5), method="exact", bounces=1, device=DEVICE)
    full = wm.propagate(scene, method="exact", bounces=1, device=DEVICE)
    assert half.indirect_shading.mean() > 0.05 * half.direct_shading.mean()
    np.testing.assert_allclose(full.indirect_shading, 2 * half.indirect_shading, rtol=1e-4, atol=1e-7)
    np.testing.assert_array_equal(full.direct_shading, half.direct_shading)


def test_more_bounces_never_darken_and_converge():
    scene = small_room()
    shadings = [wm.propagate(scene, method="exact", bounces=n, device=DEVICE).shading for n in range(4)]
    for lo, hi in zip(shadings, shadings[1:]):
        assert np.all(hi >= lo)
    steps = [float((hi - lo).sum()) for lo, hi in zip(shadings, shadings[1:])]
    assert steps[0] > steps[1] > steps[2] > 0  # a geometric series (albedo < 1)


def test_deterministic():
    scene = small_room()
    a = wm.propagate(scene, method="exact", bounces=2, device=DEVICE)
    b = wm.propagate(scene, method="exact", bounces=2, device=DEVICE)
    np.testing.assert_array_equal(a.shading, b.shading)
    np.testing.assert_array_equal(a.surface_irradiance, b.surface_irradiance)


def test_surface_irradiance_face_order_and_value():
    # one opaque cube in empty space, a light above it and in front of its -y side
    a = np.zeros((9, 9, 9, 3), np.float32)
    a[4, 4, 4] = 1
    light = wm.PointLight(position=(7.5, 1.5, 4.5), intensity=3.0, falloff="inverse_square")
    result = wm.propagate(wm.Scene(a, [light]), method="exact", device=DEVICE)
    e = result.surface_irradiance
    assert e.shape == (6, 9, 9, 9, 3)
    lit = [tuple(int(i) for i in k) for k in np.argwhere(e[..., 0] > 0)]
    assert lit == [(1, 4, 4, 4), (2, 4, 4, 4)]  # +z (index 1) and -y (index 2) only
    r2 = 2.5 ** 2 + 3.0 ** 2
    # +z face centre (5, 4.5, 4.5): cos = 2.5 / r; -y face centre (4.5, 4, 4.5): cos = 2.5 / r
    np.testing.assert_allclose(e[1, 4, 4, 4], 3.0 * 2.5 / r2 ** 1.5, rtol=1e-5)
    np.testing.assert_allclose(e[2, 4, 4, 4], 3.0 * 2.5 / r2 ** 1.5, rtol=1e-5)
    # only faces of opaque cells with an open neighbour: no face inside solid matter
    solid = np.ones((5, 5, 5, 3), np.float32)
    solid[2, 2, 2] = 0
    lit = wm.propagate(wm.Scene(solid, [wm.PointLight((2.5, 2.5, 2.5), falloff="inverse_square")]),
                       method="exact", device=DEVICE)
    assert np.count_nonzero(lit.surface_irradiance[..., 0]) == 6


# ----------------------------------------------------------------------------- transport oracle


def oracle_transmittance(sigma, p, q, steps=1500):
    """exp(-integral of sigma) along p -> q by the midpoint rule on ``steps`` pieces."""
    t = (np.arange(steps) + 0.5) / steps
    pts = p[None] + t[:, None] * (q - p)[None]
    cells = np.floor(pts).astype(int)
    shape = np.array(sigma.shape[:3])
    cells = np.clip(cells, 0, shape - 1)
    tau = sigma[cells[:, 0], cells[:, 1], cells[:, 2]].sum(axis=0) * np.linalg.norm(q - p) / steps
    return np.exp(-tau)


def oracle_face_points(centre, normal, m=16):
    """``m * m`` midpoint sub-points of the unit face."""
    axis = int(np.argmax(np.abs(normal)))
    u, v = [a for a in range(3) if a != axis]
    s = (np.arange(m) + 0.5) / m - 0.5
    pts = np.repeat(centre[None], m * m, axis=0).astype(np.float64)
    pts[:, u] += np.repeat(s, m)
    pts[:, v] += np.tile(s, m)
    return pts


def test_face_to_cell_and_face_transport_match_oracle():
    scene = small_room()
    from warp_mas.device_scene import DeviceScene, extinction_of

    transport = ir.Transport(DeviceScene(scene, DEVICE), scene.absorption, scene.albedo, theta=0.0)
    surf = transport.surfaces
    rng = np.random.default_rng(4)
    radiance = rng.uniform(0.5, 1.5, size=(1, surf.count, 3)).astype(np.float32) * surf.masks[None]
    fluence = transport.to_cells(radiance)[0].reshape(scene.shape + (3,))
    irradiance = transport.to_faces(radiance)[0]
    sigma = extinction_of(scene.absorption.reshape(-1, 3)).reshape(scene.shape + (3,)).astype(np.float64)
    open_ = scene.absorption < 1
    cells = [(9, 3, 4), (7, 7, 10), (3, 2, 6)]  # the last two: in the slab, beside the block
    for cell in cells:
        p = np.array(cell) + 0.5
        want = np.zeros(3)
        for f in range(surf.count):
            c, n = surf.centres[f].astype(np.float64), surf.normals[f].astype(np.float64)
            if np.dot(p - c, n) <= 0:
                continue
            pts = oracle_face_points(c, n)
            d = p[None] - pts
            r = np.linalg.norm(d, axis=1)
            omega = np.mean(np.abs(d @ n) / r ** 3)  # solid angle of the face (area 1)
            want += radiance[0, f] * omega * oracle_transmittance(sigma, c + 1e-3 * n, p)
        want *= open_[cell]
        np.testing.assert_allclose(fluence[cell], want, rtol=0.01)
    for g in rng.choice(surf.count, 3, replace=False):
        cg, ng = surf.centres[g].astype(np.float64), surf.normals[g].astype(np.float64)
        want = np.zeros(3)
        for f in range(surf.count):
            c, n = surf.centres[f].astype(np.float64), surf.normals[f].astype(np.float64)
            if np.dot(cg - c, n) <= 0 or np.dot(c - cg, ng) <= 0:
                continue
            pts = oracle_face_points(c, n)
            d = cg[None] - pts
            r = np.linalg.norm(d, axis=1)
            factor = np.mean(np.abs(d @ n) * np.abs(d @ ng) / r ** 4)
            want += radiance[0, f] * factor * oracle_transmittance(sigma, c + 1e-3 * n, cg + 1e-3 * ng)
        np.testing.assert_allclose(irradiance[g], want * surf.masks[g], rtol=0.01, atol=1e-6)


# ----------------------------------------------------------------------------- closed form


def test_one_bounce_fluence_above_lambertian_floor():
    # a 48 x 48 floor (albedo rho), a point light at height H above it: the fluence rate at a
    # point P at height h is the integral over the floor of L(x) cos_x / |P - x|^2, with
    # L = rho E / pi and E = I H / d^3 (d: light to x). Integrated here on a 0.05-cell grid.
    n, rho, intensity, H = 48, 0.6, 40.0, 4.5
    a = np.zeros((10, n, n, 3), np.float32)
    a[0] = 1
    albedo = np.zeros_like(a)
    albedo[0] = rho
    light = (1 + H, 24.0, 24.0)
    scene = wm.Scene(a, [wm.PointLight(light, intensity=intensity, falloff="inverse_square")], albedo=albedo)
    result = wm.propagate(scene, method="exact", bounces=1, device=DEVICE)
    h = 0.05
    xs = np.arange(0, n, h) + h / 2
    X, Y = np.meshgrid(xs, xs, indexing="ij")
    d2 = (X - light[1]) ** 2 + (Y - light[2]) ** 2 + H ** 2
    radiance = rho / np.pi * intensity * H / d2 ** 1.5
    for cell in [(3, 24, 24), (2, 30, 18), (6, 10, 40), (1, 24, 35)]:
        p = np.array(cell) + 0.5
        height = p[0] - 1.0
        r2 = (X - p[1]) ** 2 + (Y - p[2]) ** 2 + height ** 2
        want = np.sum(radiance * height / r2 ** 1.5) * h * h
        np.testing.assert_allclose(result.indirect_shading[cell][0], want, rtol=0.03)


# ----------------------------------------------------------------------------- validation


def test_scene_albedo_validation():
    a = np.zeros((4, 4, 4, 3), np.float32)
    light = [wm.PointLight((2.0, 2.0, 2.0))]
    with pytest.raises(ValueError, match="albedo must have the absorption grid's shape"):
        wm.Scene(a, light, albedo=np.zeros((4, 4, 3, 3)))
    with pytest.raises(ValueError, match=r"albedo must be in \[0, 1\].*index \(1, 2, 3, 0\)"):
        bad = np.zeros_like(a)
        bad[1, 2, 3, 0] = 1.5
        wm.Scene(a, light, albedo=bad)
    with pytest.raises(ValueError, match="albedo must be finite"):
        wm.Scene(a, light, albedo=np.full_like(a, np.nan))
    with pytest.raises(TypeError, match="albedo must be an array"):
        wm.Scene(a, light, albedo="white")
    with pytest.raises(TypeError):
        wm.Scene(a, light, 1.0, None, "x", [], {}, [], None, np.zeros_like(a))  # albedo is keyword-only
    assert wm.Scene(a, light, albedo=np.full_like(a, 0.5)).replace(name="b").albedo[0, 0, 0, 0] == 0.5


def test_bounces_validation():
    scene = small_room()
    with pytest.raises(ValueError, match="needs method='exact'"):
        wm.propagate(scene, method="bresenham", bounces=1, device=DEVICE)
    with pytest.raises(ValueError, match="bounces must be >= 0"):
        wm.propagate(scene, method="exact", bounces=-1, device=DEVICE)
    with pytest.raises(TypeError, match="bounces must be an int"):
        wm.propagate(scene, method="exact", bounces=True, device=DEVICE)
    with pytest.raises(ValueError, match=r"bounces must be in \[0, 64\]"):
        wm.propagate(scene, method="exact", bounces=65, device=DEVICE)
    flat = scene.replace(lights=[wm.PointLight((9.5, 6.3, 8.1), falloff="none")])
    with pytest.raises(ValueError, match=r"falloff='inverse_square'.*lights\[0\]\.falloff is 'none'"):
        wm.propagate(flat, method="exact", bounces=1, device=DEVICE)
    a2 = np.zeros((8, 8, 3), np.float32)
    with pytest.raises(ValueError, match="falloff='inverse'"):
        wm.propagate(wm.Scene(a2, [wm.PointLight((4.0, 4.0), falloff="inverse_square")]), method="exact",
                     bounces=1, device=DEVICE)
    with pytest.raises(ValueError, match="surface_irradiance needs"):
        wm.propagate(scene, method="bresenham", device=DEVICE).surface_irradiance


# ----------------------------------------------------------------------------- scene files, CLI, files

ROOM_TOML = """
[grid]
shape = [8, 10, 12]

[materials]
red = { absorption = "opaque", albedo = [0.6, 0.1, 0.1] }
fog = { absorption = [0.2, 0.2, 0.2], albedo = [0.9, 0.9, 0.9] }
plain = [0.5, 0.5, 0.5]

[[objects]]
shape = "box"
min = [0, 0, 0]
max = [1, 10, 12]
material = "red"

[[objects]]
shape = "box"
min = [1, 0, 0]
max = [8, 10, 1]
material = "red"
albedo = [0.0, 0.5, 1.0]

[[objects]]
shape = "box"
min = [3, 3, 3]
max = [4, 4, 4]
material = "plain"

[[lights]]
position = [6.5, 5.5, 6.5]
intensity = 10.0
falloff = "inverse_square"

[render]
method = "exact"
bounces = 1
"""


def test_scene_file_material_tables_and_bounces(tmp_path):
    scene = wm.loads_scene(ROOM_TOML)
    assert scene.render["bounces"] == 1
    np.testing.assert_array_equal(scene.absorption[0, 5, 5], (1, 1, 1))
    np.testing.assert_allclose(scene.albedo[0, 5, 5], (0.6, 0.1, 0.1))   # the material's albedo
    np.testing.assert_allclose(scene.albedo[4, 5, 0], (0.0, 0.5, 1.0))   # the object's override
    np.testing.assert_array_equal(scene.albedo[3, 3, 3], (0, 0, 0))      # plain [r, g, b]: albedo 0
    result = wm.propagate(scene, device=DEVICE)  # bounces from [render]
    assert result.bounces == 1 and result.indirect_shading.max() > 0
    plain = wm.loads_scene(ROOM_TOML.replace("bounces = 1", "bounces = 0"))
    assert wm.propagate(plain, device=DEVICE).bounces == 0
    assert wm.loads_scene(ROOM_TOML.replace('red = { absorption = "opaque", albedo = [0.6, 0.1, 0.1] }',
                                            "red = [1, 1, 1]")).albedo[0, 5, 5].tolist() == [0, 0, 0]


@pytest.mark.parametrize("old, new, match", [
    ("albedo = [0.6, 0.1, 0.1] }", "albedo = [0.6, 1.1, 0.1] }", r"materials\.red\.albedo.*\[0, 1\]"),
    ('absorption = "opaque", albedo', 'absorption = "glass", albedo', r"materials\.red\.absorption"),
    ('absorption = "opaque", albedo', 'absorbtion = "opaque", albedo', r"materials\.red"),
    ("albedo = [0.0, 0.5, 1.0]", "albedo = [0.0, 0.5]", r"objects\[1\]\.albedo"),
    ("bounces = 1", "bounces = -1", r"render\.bounces"),
    ("bounces = 1", 'bounces = "two"', r"render\.bounces"),
])
def test_scene_file_albedo_errors(old, new, match):
    assert old in ROOM_TOML
    with pytest.raises((ValueError, TypeError), match=match):
        wm.loads_scene(ROOM_TOML.replace(old, new))


def test_cli_bounces_and_exr_layers(tmp_path, capsys):
    from warp_mas.cli import main

    path = tmp_path / "room.toml"
    path.write_text(ROOM_TOML)
    assert main(["render", str(path), "-o", str(tmp_path / "out"), "--bounces", "2", "--device", DEVICE]) == 0
    assert "bounces=2" in capsys.readouterr().out
    data = wm.read_exr(tmp_path / "out" / "room.exr")
    assert data.metadata["bounces"] == 2
    np.testing.assert_allclose(data.direct + data.indirect, data.shading, rtol=1e-6, atol=1e-7)
    assert data.indirect.max() > 0
    direct = wm.propagate(wm.load_scene(path), bounces=0, device=DEVICE)
    np.testing.assert_array_equal(data.direct, direct.shading)
    # refused before anything is written
    assert main(["render", str(path), "-o", str(tmp_path / "bad"), "--bounces", "1", "--method", "bresenham"]) == 2
    assert "needs method='exact'" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()


def test_view_shows_albedo_times_face_irradiance():
    # a camera looking at the red wall (x = 0) from inside the room: the pixel is albedo * E
    scene = wm.loads_scene(ROOM_TOML)
    result = wm.propagate(scene, bounces=1, device=DEVICE)
    camera = wm.Camera(position=(4.5, 5.5, 10.0), look_at=(4.5, 5.5, 0.0), up=(1, 0, 0), fov_deg=2.0, size=(3, 3))
    image = wm.render_view(scene, result, camera, ambient=0.0, device=DEVICE)
    want = scene.albedo[4, 5, 0] * result.surface_irradiance[5, 4, 5, 0]  # +x face of cell (4, 5, 0)
    np.testing.assert_allclose(image[1, 1], want, rtol=1e-5)
    assert image[1, 1, 2] > image[1, 1, 0]  # the blue-green override, not the red material


# ----------------------------------------------------------------------------- gradients


def test_vjp_with_bounces_matches_finite_differences():
    # a small room with a semi-opaque slab; L = sum(cot * shading) with two bounces; central
    # differences in float64 of the float32 forward (steps chosen well above its rounding)
    scene = small_room()
    scene = scene.replace(absorption=scene.absorption[:8, :10, :12], albedo=scene.albedo[:8, :10, :12],
                          lights=[wm.PointLight((6.5, 5.3, 7.1), intensity=50.0, falloff="inverse_square")])
    a = scene.absorption.copy()
    a[-1], a[:, :, -1], a[:, -1] = 1, 1, 1  # close the cut room
    al = scene.albedo.copy()
    al[a.min(axis=-1) >= 1] = np.maximum(al[a.min(axis=-1) >= 1], 0.4)
    scene = scene.replace(absorption=a, albedo=al)
    rng = np.random.default_rng(3)
    cot = rng.uniform(0.0, 1.0, scene.absorption.shape).astype(np.float32)
    grads = wm.vjp(scene, cot, method="exact", bounces=2, device=DEVICE)

    def loss(s):
        r = wm.propagate(s, method="exact", bounces=2, cluster_theta=0.0, device=DEVICE)
        return float(np.sum(cot.astype(np.float64) * r.shading))

    for cell in [(0, 4, 5), (3, 4, 0)]:  # floor, red wall
        for c in range(3):
            h = 0.05
            up, down = scene.albedo.copy(), scene.albedo.copy()
            up[cell + (c,)] += h
            down[cell + (c,)] -= h
            fd = (loss(scene.replace(albedo=up)) - loss(scene.replace(albedo=down))) / (2 * h)
            np.testing.assert_allclose(grads["albedo"][cell + (c,)], fd, rtol=1e-3, atol=1e-4)
    for cell in [(6, 3, 9), (2, 3, 3)]:  # in the slab (reflected light crosses it), open air
        for c in range(3):
            h = 0.02 if scene.absorption[cell + (c,)] > 0.05 else 0.01
            up, down = scene.absorption.copy(), scene.absorption.copy()
            up[cell + (c,)] += h
            down[cell + (c,)] = max(0.0, down[cell + (c,)] - h)
            step = up[cell + (c,)] - down[cell + (c,)]
            fd = (loss(scene.replace(absorption=up)) - loss(scene.replace(absorption=down))) / step
            np.testing.assert_allclose(grads["absorption"][cell + (c,)], fd, rtol=0.03, atol=1e-3)
    with pytest.raises(ValueError, match="per_light_cotangent is not supported"):
        wm.vjp(scene, cot, method="exact", bounces=1, per_light_cotangent=cot[None], device=DEVICE)


def test_several_lights_combine_their_totals():
    # combine applies to each light's total: shading = mean (or sum) of per_light, each light's
    # per_light is its direct plus its own reflected light, and per_light=False agrees
    base = small_room()
    lights = [base.lights[0], wm.PointLight((3.5, 10.5, 12.5), intensity=20.0, color=(1, 0.5, 0.2),
                                            falloff="inverse_square")]
    scene = base.replace(lights=lights)
    for combine, weight in (("mean", 0.5), ("sum", 1.0)):
        both = wm.propagate(scene, method="exact", combine=combine, bounces=1, device=DEVICE)
        np.testing.assert_allclose(both.shading, weight * both.per_light.sum(axis=0), rtol=1e-5, atol=1e-6)
        one = wm.propagate(base.replace(lights=lights[1:]), method="exact", bounces=1, device=DEVICE)
        np.testing.assert_allclose(both.per_light[1], one.shading, rtol=1e-5, atol=1e-6)
        combined = wm.propagate(scene, method="exact", combine=combine, bounces=1, per_light=False, device=DEVICE)
        np.testing.assert_allclose(combined.shading, both.shading, rtol=1e-5, atol=1e-6)
        assert combined.per_light is None
