"""Queries that trace the scene (shgrid/volume/query_scene.py ↔ kernels/query_scene.cl ↔
shgrid/reference/query_scene.py): leak "trace" against the other leak modes (kernels/query.cl) on one
baked level, and exact direct light."""

import dataclasses

import numpy as np
import pytest

from shgrid import cli
from shgrid.bake import BakeSettings, bake
from shgrid.core.errors import ShgridError
from shgrid.core.grid import Grid
from shgrid.scene import load_scene
from shgrid.volume import ProbeVolume

from conftest import BLACK_FLOOR_AND_LIGHT, RTOL_FURNACE, SCENES, SLAB, SQUARE_LAMP, random_unit, write_scene

LUMINANCE = np.array([0.2126, 0.7152, 0.0722])


@pytest.fixture(scope="module")
def two_rooms():
    scene = load_scene(SCENES / "two_rooms.toml")
    g = scene.grid
    scene = dataclasses.replace(scene, grid=Grid(g.bounds_min, g.bounds_max, (10, 3, 4)))
    vol, _ = bake(scene, BakeSettings.from_scene(scene, face_size=8, bounces=3))
    return scene, vol


def room_points(rng, xlo, xhi, n=1500):
    p = np.stack([rng.uniform(xlo, xhi, n), rng.uniform(0.1, 2.4, n), rng.uniform(-1.9, 1.9, n)], axis=1)
    return p, random_unit(rng, n)


@pytest.mark.parametrize("half", [False, True])
@pytest.mark.parametrize("leak", ["none", "validity", "visibility", "trace"])
def test_kernel_matches_reference(two_rooms, leak, half, rng):
    scene, vol = two_rooms
    p, n = room_points(rng, -3.9, 3.9, 400)
    kw = dict(leak=leak, scene=scene if leak == "trace" else None, half=half)
    a = vol.irradiance(p, n, **kw)
    b = vol.irradiance(p, n, reference=True, **kw)
    # float32 vs float64; a point whose probe-segment grazes an edge may flip (a handful of points).
    close = np.isclose(a, b, rtol=1e-4, atol=1e-5).all(axis=1)
    assert close.mean() > 0.99, f"{leak}: {np.count_nonzero(~close)} points differ"


def test_dark_room_next_to_the_wall(two_rooms, rng):
    # Within one probe cell (0.87 m here) of the shared wall, in the dark room: the bake itself
    # gathers bounces only from probes that see each hit, so what is left is the query's leak.
    scene, vol = two_rooms
    cell = vol.grid.spacing[0]
    pd, nd = room_points(rng, 0.06, 0.05 + cell)
    pl, nl = room_points(rng, -3.9, -0.06)
    ratio = {}
    for leak in ("none", "visibility", "trace"):
        kw = dict(leak=leak, scene=scene if leak == "trace" else None)
        ratio[leak] = (vol.irradiance(pd, nd, **kw) @ LUMINANCE).mean() / (vol.irradiance(pl, nl, **kw) @ LUMINANCE).mean()
    assert ratio["none"] > 0.05, ratio              # plain trilinear leaks through the wall
    assert ratio["visibility"] < 0.05, ratio        # the targets: under 5 % here, 1 % traced
    assert ratio["trace"] < 0.01, ratio
    assert ratio["trace"] <= ratio["visibility"] < ratio["none"] / 3


def test_default_leak_mode(two_rooms, rng):
    scene, vol = two_rooms
    p, n = room_points(rng, -3.9, 3.9, 50)
    np.testing.assert_array_equal(vol.irradiance(p, n), vol.irradiance(p, n, leak="visibility"))
    np.testing.assert_array_equal(vol.irradiance(p, n, scene=scene), vol.irradiance(p, n, leak="trace", scene=scene))


def test_point_light_exact_direct(tmp_path):
    # A black floor, a point light and a blocker: exact direct light is I·cosθ/d² where the light
    # is visible and 0 in the blocker's shadow, with no order-2 error.
    scene = load_scene(write_scene(tmp_path, BLACK_FLOOR_AND_LIGHT + """
[[object]]
shape = "box"
min = [1.4, 0.4, -0.1]
max = [1.6, 0.6, 0.1]
material = "black"
[grid]
min = [-2, 0.05, -2]
max = [2, 1, 2]
dims = [3, 2, 3]
"""))
    vol, _ = bake(scene, BakeSettings.from_scene(scene, face_size=4, bounces=1))
    x = np.array([[0.3, 0.0, 0.2], [-1.0, 0.0, 0.5], [3.0, 0.0, 0.0]])  # the last is in the shadow
    e = vol.irradiance(x, np.tile((0, 1, 0), (3, 1)), scene=scene, direct="exact")[:, 0]
    w = np.array([0, 1, 0]) - x
    d = np.linalg.norm(w, axis=1)
    expected = 10 * w[:, 1] / d**3
    np.testing.assert_allclose(e[:2], expected[:2], rtol=1e-5)
    assert abs(e[2]) < 1e-6


def test_furnace_exact_direct(rng):
    scene = load_scene(SCENES / "furnace.toml")
    vol, _ = bake(scene, BakeSettings.from_scene(scene, face_size=8))
    # Points on the floor (y = -1) facing up: direct π·Le from the glowing walls, the rest from the
    # indirect layer: 2π in all.
    p = np.stack([rng.uniform(-0.8, 0.8, 300), np.full(300, -1.0), rng.uniform(-0.8, 0.8, 300)], axis=1)
    e = vol.irradiance(p, np.tile((0, 1, 0), (300, 1)), scene=scene, direct="exact", direct_samples=64)
    np.testing.assert_allclose(e.mean(axis=0), 2 * np.pi, rtol=RTOL_FURNACE)


# conftest's lamp and slab over a floor; ``double_sided`` makes a lamp the emitters' closed form
# cannot take (it shines from both sides): kernels/direct.h samples it by MIS.
FLOOR_AND_GRID = """
[[object]]
shape = "quad"
corner = [-2, 0, 2]
edge1 = [4, 0, 0]
edge2 = [0, 0, -4]
material = "slab"
[grid]
min = [-1, 0.1, -1]
max = [1, 0.8, 1]
dims = [2, 2, 2]
"""


@pytest.mark.parametrize("extra, whole", [("", True), ("\ndouble_sided = true", False)])
def test_exact_direct_matches_the_mirror(tmp_path, rng, extra, whole):
    # The query's direct light, point by point, against shgrid.reference.capture.direct_irradiance
    # on the same counters (seed, point, ray 0): the emitters whole (closed form less the hidden
    # part) or by MIS, penumbra included; kept >= 0 as the kernel keeps it.
    from shgrid.reference import capture as ref

    lamp = SQUARE_LAMP.replace("emission = [2, 2, 2]", "emission = [3, 2, 1]" + extra)
    scene = load_scene(write_scene(tmp_path, lamp + SLAB + FLOOR_AND_GRID))
    a = ref.scene_arrays(scene)
    assert a.whole == whole
    g = scene.grid
    zero = np.zeros(g.shape + (9, 3), np.float32)
    vol = ProbeVolume(zero, g.bounds_min, g.bounds_max, indirect=zero)
    m = 400
    p = np.stack([rng.uniform(-0.9, 0.9, m), rng.uniform(0.02, 0.4, m), rng.uniform(-0.9, 0.9, m)], axis=1)
    n = random_unit(rng, m)
    n[:, 1] = np.abs(n[:, 1])
    e = vol.irradiance(p, n, scene=scene, direct="exact", direct_samples=16, seed=5, leak="none")
    nn = n / np.linalg.norm(n, axis=1, keepdims=True)
    expect = np.maximum(ref.direct_irradiance(a, p.astype(np.float32), nn, 5, np.arange(m), np.zeros(m, int), 16,
                                              whole=True), 0.0)
    # float32 vs float64; a shadow ray grazing the slab's edge may flip (a handful of points).
    close = np.isclose(e, expect, rtol=1e-4, atol=1e-5).all(axis=1)
    assert close.mean() > 0.99, f"{np.count_nonzero(~close)} points differ"
    assert (expect[:, 0] > 0).mean() > 0.5 and (expect[:, 0] == 0).any()


def test_errors(two_rooms, tmp_path, capsys):
    scene, vol = two_rooms
    p, n = np.zeros((1, 3)), np.ones((1, 3))
    with pytest.raises(ShgridError, match=r"direct light 'exact' needs the scene \(--scene SCENE\)"):
        vol.irradiance(p, n, direct="exact")
    with pytest.raises(ShgridError, match=r"leak mode 'trace' needs the scene"):
        vol.irradiance(p, n, leak="trace")
    with pytest.raises(ShgridError, match=r"unknown leak mode 'walls'"):
        vol.irradiance(p, n, leak="walls")
    plain = ProbeVolume(vol.coeffs, vol.grid.bounds_min, vol.grid.bounds_max)
    with pytest.raises(ShgridError, match=r"leak mode 'visibility' needs the volume's visibility layer"):
        plain.irradiance(p, n, leak="visibility")
    with pytest.raises(ShgridError, match=r"direct light 'exact' needs the volume's indirect\. layer"):
        plain.irradiance(p, n, scene=scene, direct="exact")


def test_visibility_layer_round_trip(two_rooms, tmp_path):
    _, vol = two_rooms
    for suffix in (".exr", ".npz"):
        vol.save(tmp_path / f"v{suffix}")
        back = ProbeVolume.load(tmp_path / f"v{suffix}")
        np.testing.assert_array_equal(back.visibility, vol.visibility)
    assert vol.visibility.shape == vol.grid.shape + (64, 2)


def test_cli_leak_and_direct(two_rooms, tmp_path, capsys):
    scene, vol = two_rooms
    vol.save(tmp_path / "v.exr")
    rng = np.random.default_rng(3)
    p, n = room_points(rng, 0.06, 0.5, 20)
    np.save(tmp_path / "p.npy", np.hstack([p, n]))
    args = ["query", str(tmp_path / "v.exr"), str(tmp_path / "p.npy"), "-o", str(tmp_path / "e.npy"), "--force"]
    assert cli.main(args + ["--leak", "trace", "--scene", str(SCENES / "two_rooms.toml")]) == 0
    np.testing.assert_allclose(np.load(tmp_path / "e.npy"), vol.irradiance(p, n, leak="trace", scene=scene), atol=1e-6)
    assert cli.main(args + ["--direct", "exact"]) == 2
    assert "--direct exact needs --scene SCENE" in capsys.readouterr().err
    assert cli.main(args + ["--direct", "exact", "--scene", str(SCENES / "two_rooms.toml")]) == 0


@pytest.mark.parametrize("leak", ["visibility", "trace"])
def test_relocated_probes_kernel_matches_reference(two_rooms, leak, rng):
    # A relocation layer (random offsets within the cells): the kernels measure the leak tests from
    # the moved probes as the float64 mirrors do.
    scene, vol = two_rooms
    half = 0.45 * vol.grid.spacing
    moved = ProbeVolume(vol.coeffs, vol.grid.bounds_min, vol.grid.bounds_max, vol.validity, vol.indirect,
                        visibility=vol.visibility, relocation=rng.uniform(-half, half, vol.grid.shape + (3,)))
    p, n = room_points(rng, -3.9, 3.9, 400)
    kw = dict(leak=leak, scene=scene if leak == "trace" else None)
    a = moved.irradiance(p, n, **kw)
    b = moved.irradiance(p, n, reference=True, **kw)
    close = np.isclose(a, b, rtol=1e-4, atol=1e-5).all(axis=1)
    assert close.mean() > 0.99, f"{leak}: {np.count_nonzero(~close)} points differ"
    assert not np.allclose(a, vol.irradiance(p, n, **kw), rtol=1e-3)   # the offsets are used


def test_trace_looks_at_the_moved_probe(tmp_path):
    # A wall at x = 0.8 between a point at x = 0.3 and probe 1's grid point (x = 1): moved to
    # x = 0.6, in front of the wall, the probe is seen and blended with its trilinear weight.
    scene = load_scene(write_scene(tmp_path, """
[[material]]
name = "grey"
albedo = [0.5, 0.5, 0.5]
[[object]]
shape = "quad"
corner = [0.8, -5, -5]
edge1 = [0, 10, 0]
edge2 = [0, 0, 10]
material = "grey"
[sky]
radiance = [1, 1, 1]
[grid]
min = [0, 0, 0]
max = [1, 0, 0]
dims = [2, 1, 1]
"""))
    c = np.zeros((1, 1, 2, 9, 3))
    c[0, 0, :, 0] = [[1.0] * 3, [3.0] * 3]
    offsets = np.zeros((1, 1, 2, 3))
    offsets[0, 0, 1, 0] = -0.4
    p, n = np.array([[0.3, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]])
    kw = dict(leak="trace", scene=scene, normal_offset=0.0)
    still = ProbeVolume(c, (0, 0, 0), (1, 0, 0))
    moved = ProbeVolume(c, (0, 0, 0), (1, 0, 0), relocation=offsets)
    e_l00 = np.pi * np.sqrt(1 / (4 * np.pi))        # E of L00 = 1 (A_0 Y_00)
    for reference in (False, True):
        np.testing.assert_allclose(still.irradiance(p, n, reference=reference, **kw), e_l00 * 1.0, rtol=1e-5)
        np.testing.assert_allclose(moved.irradiance(p, n, reference=reference, **kw), e_l00 * (0.7 + 0.3 * 3.0),
                                   rtol=1e-5)


@pytest.mark.parametrize("kw", [dict(leak="trace"), dict(leak="visibility", direct="exact", direct_samples=4)])
def test_reordered_traced_query_gives_the_same_bits(two_rooms, kw, rng, monkeypatch):
    import shgrid.volume.query as query_mod

    monkeypatch.setattr(query_mod, "BUCKET_POINTS", 4)  # several buckets for these few points
    scene, vol = two_rooms
    p, n = room_points(rng, -3.9, 3.9, 600)
    plain = vol.irradiance(p, n, scene=scene, reorder=False, **kw)
    assert not np.array_equal(query_mod.query_order(vol, p), np.arange(len(p)))
    # each point keeps its own index, hence its own light samples
    np.testing.assert_array_equal(vol.irradiance(p, n, scene=scene, chunk=250, **kw), plain)
