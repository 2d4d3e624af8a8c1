"""The bake loop (shgrid.bake.run): closed forms, validity, determinism, metadata, a scene that
emits nothing, the bake and query commands."""

import dataclasses
import json
import os
import warnings

import numpy as np
import pytest

from shgrid import cli
from shgrid.core import sh
from shgrid.bake import BakeSettings, RunOptions, bake
from shgrid.core.errors import ShgridWarning
from shgrid.scene import load_scene
from shgrid.volume.volume import ProbeVolume

from conftest import BLACK_FLOOR_AND_LIGHT, LAMP_CORNER, RTOL_FURNACE, SCENES, random_unit, write_scene

def probe_irradiance(vol, normal=(0, 1, 0)):
    p = vol.grid.positions().reshape(-1, 3)
    return vol.irradiance(p, np.tile(normal, (len(p), 1)), normal_offset=0.0)


@pytest.fixture(scope="module")
def furnace():
    return load_scene(SCENES / "furnace.toml")


@pytest.mark.parametrize("bounces", [0, 1, 2, 3, 4, "auto"])
def test_furnace_closed_form(furnace, bounces):
    vol, report = bake(furnace, BakeSettings.from_scene(furnace, face_size=8, bounces=bounces))
    rho, le = 0.5, 1.0
    expected = np.pi * le / (1 - rho) if bounces == "auto" else np.pi * le * sum(rho**k for k in range(bounces + 1))
    e = probe_irradiance(vol)
    np.testing.assert_allclose(e.mean(axis=0), expected, rtol=RTOL_FURNACE, err_msg=f"bounces={bounces}")
    assert np.abs(e / expected - 1).max() < 3 * RTOL_FURNACE
    if bounces == "auto":
        assert report.converged and 8 <= report.bounces <= 14  # 0.5**b below 0.1 % of the total
    else:
        assert report.bounces == bounces
    # The indirect layer: everything but the emitters seen directly (Le).
    ind = vol.irradiance(vol.grid.positions().reshape(-1, 3), np.tile((0, 1, 0), (vol.grid.count, 1)),
                         normal_offset=0.0, layer="indirect")
    np.testing.assert_allclose(ind.mean(axis=0), expected - np.pi * le, rtol=RTOL_FURNACE, atol=1e-6)


def test_open_space_under_a_constant_sky(tmp_path):
    scene = load_scene(write_scene(tmp_path, """
[sky]
radiance = [0.2, 0.3, 0.5]
[grid]
min = [0, 0, 0]
max = [1, 1, 1]
dims = [2, 2, 2]
"""))
    vol, _ = bake(scene, BakeSettings.from_scene(scene, face_size=4))
    p = np.random.default_rng(1).uniform(0, 1, (200, 3))
    np.testing.assert_allclose(vol.irradiance(p, random_unit(np.random.default_rng(2), 200)),
                               np.broadcast_to(np.pi * np.array([0.2, 0.3, 0.5]), (200, 3)), rtol=1e-5)


def test_point_light_over_a_floor(tmp_path):
    # A black floor (no reflection) and a point light 1 m above it: the floor-level probes hold the
    # light analytically, E(n) = I/d² Σ Â_l Y_lm(n) Y_lm(l), the order-2 image of I·cosθ/d².
    scene = load_scene(write_scene(tmp_path, BLACK_FLOOR_AND_LIGHT + """
[grid]
min = [-2, 0, -2]
max = [2, 1, 2]
dims = [5, 2, 5]
"""))
    vol, _ = bake(scene, BakeSettings.from_scene(scene, face_size=8))
    p = vol.grid.positions().reshape(-1, 3)
    floor = np.flatnonzero(p[:, 1] == 0)
    e = vol.irradiance(p[floor], np.tile((0, 1, 0), (len(floor), 1)), normal_offset=0.0)[:, 0]
    w = np.array([0, 1, 0]) - p[floor]
    d = np.linalg.norm(w, axis=1)
    l = w / d[:, None]
    order2 = 10 / d**2 * ((sh.basis(l) * sh.A_HAT) @ sh.basis(np.array([0, 1, 0])))
    np.testing.assert_allclose(e, order2, rtol=1e-5)
    true = 10 * l[:, 1] / d**2                      # I cosθ / d²
    # Order-2 truncation of the clamped cosine: +6.25 % at normal incidence, more at grazing light.
    assert np.abs(e[d < 1.5] / true[d < 1.5] - 1).max() < 0.1


# Two probes under a sky; the one at x = 1 stands inside a closed box.
BOXED_PROBE = """
[[material]]
name = "grey"
albedo = [0.5, 0.5, 0.5]
[[object]]
shape = "box"
min = [0.9, -0.1, -0.1]
max = [1.1, 0.1, 0.1]
material = "grey"
[sky]
radiance = [1, 1, 1]
[grid]
min = [0, 0, 0]
max = [1, 0, 0]
dims = [2, 1, 1]
"""


def test_probe_inside_a_closed_box_is_invalid(tmp_path):
    scene = load_scene(write_scene(tmp_path, BOXED_PROBE))
    vol, report = bake(scene, BakeSettings.from_scene(scene, face_size=8, bounces=1, relocate=False))
    assert vol.validity.reshape(-1).tolist() == [1.0, 0.0]
    assert report.invalid_probes == 1 and vol.relocation is None
    # Relocation moves it out of the box (0.2 m wide; it may go 0.45 m): valid, and recorded.
    vol, report = bake(scene, BakeSettings.from_scene(scene, face_size=8, bounces=1))
    assert vol.validity.reshape(-1).tolist() == [1.0, 1.0] and report.relocated_probes == 1
    assert not vol.relocation[0, 0, 0].any() and 0.1 < abs(vol.relocation[0, 0, 1, 0]) <= 0.45 + 1e-6


def test_determinism_and_brick_size(furnace):
    s = BakeSettings.from_scene(furnace, face_size=8, bounces=3, texel_samples=2)
    a, _ = bake(furnace, s)
    b, _ = bake(furnace, s)
    c, _ = bake(furnace, s, RunOptions(brick_probes=1))
    for other in (b, c):
        assert np.array_equal(a.coeffs, other.coeffs) and np.array_equal(a.indirect, other.indirect)
        assert np.array_equal(a.validity, other.validity)
    d, _ = bake(furnace, dataclasses.replace(s, seed=7))
    assert not np.array_equal(a.coeffs, d.coeffs)


def test_cli_bake_then_query(tmp_path, capsys):
    out = tmp_path / "furnace.exr"
    assert cli.main(["bake", str(SCENES / "furnace.toml"), "-o", str(out), "--dims", "2", "2", "2",
                     "--face-size", "8", "--bounces", "2", "--save-cubemaps", str(tmp_path), "--probe", "1", "0", "1"]) == 0
    assert "8 probes, 0 invalid, 0 relocated, 2 bounce(s)" in capsys.readouterr().out
    vol = ProbeVolume.load(out)
    meta = vol.meta
    assert meta["scene"] == "furnace" and meta["bounces_reached"] == 2 and meta["settings"]["face_size"] == 8
    assert meta["settings"]["relocate"] is True and meta["relocated_probes"] == 0
    assert len(meta["scene_hash"]) == 64 and "capture" in meta["seconds"]
    cube = (tmp_path / "probe_1_0_1.exr")
    assert cube.exists() and len(list(tmp_path.glob("probe_*.exr"))) == 1
    from shgrid.io import exr

    np.testing.assert_allclose(exr.read_cubemap(str(cube)).mean(), 1.75, rtol=RTOL_FURNACE)  # Le (1 + ρ + ρ²)
    # The cube maps are outputs too: kept unless --force.
    before = cube.read_bytes()
    assert cli.main(["bake", str(SCENES / "furnace.toml"), "-o", str(tmp_path / "again.exr"), "--face-size", "4",
                     "--save-cubemaps", str(tmp_path), "--probe", "1", "0", "1"]) == 2
    assert "probe_1_0_1.exr: already exists; pass --force" in capsys.readouterr().err
    assert cube.read_bytes() == before and not (tmp_path / "again.exr").exists()
    pts = np.array([[0, 0, 0, 0, 1, 0], [0.2, 0.1, 0, 1, 0, 0]], np.float64)
    np.save(tmp_path / "p.npy", pts)
    assert cli.main(["query", str(out), str(tmp_path / "p.npy"), "-o", str(tmp_path / "e.npy")]) == 0
    np.testing.assert_allclose(np.load(tmp_path / "e.npy"), np.pi * 1.75, rtol=RTOL_FURNACE)


def test_cli_bake_errors(tmp_path, capsys):
    bad = write_scene(tmp_path, "[grid]\nmin = [0, 0, 0]\nmax = [1, 1, 1]\ndims = [0, 1, 1]\n")
    assert cli.main(["bake", str(bad), "-o", str(tmp_path / "v.exr")]) == 2
    assert "dims" in capsys.readouterr().err
    assert cli.main(["bake", str(SCENES / "furnace.toml"), "-o", str(tmp_path / "v.exr"), "--bounces", "x"]) == 2
    assert 'shgrid: error: --bounces must be a whole number of bounces or "auto", got "x"' in capsys.readouterr().err
    assert cli.main(["bake", str(SCENES / "furnace.toml"), "-o", str(tmp_path / "nodir" / "v.exr")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert not list(tmp_path.glob("*.exr"))


def test_meta_is_json_and_records_the_settings(furnace, tmp_path):
    vol, _ = bake(furnace, BakeSettings.from_scene(furnace, face_size=4, bounces=1))
    vol.save(tmp_path / "v.exr")
    import OpenEXR

    with OpenEXR.File(str(tmp_path / "v.exr")) as f:
        meta = json.loads(f.header()["shgrid_meta"])
    assert meta["settings"]["light_samples"] == BakeSettings().light_samples and meta["converged"] is True


def test_batch_bakes_the_others_when_one_fails(tmp_path, capsys):
    bad = write_scene(tmp_path, "[[object]]\nshape = \"box\"\nmin = [0, 0, 0]\nmax = [1, 1, 1]\nmaterial = \"nope\"\n",
                      name="bad.toml")
    outdir = tmp_path / "out"
    outdir.mkdir()
    code = cli.main(["bake", str(bad), str(SCENES / "furnace.toml"), "-o", str(outdir) + os.sep,
                     "--face-size", "4", "--bounces", "1"])
    err = capsys.readouterr().err
    assert code == 2
    assert 'material "nope" is not defined' in err and "1 of 2 scenes failed" in err
    assert (outdir / "furnace.exr").exists() and not (outdir / "bad.exr").exists()


# --- a scene that emits nothing ---------------------------------------------------------------

GREY_BOX = """
[[material]]
name = "grey"
albedo = [0.5, 0.5, 0.5]
[[object]]
shape = "box"
min = [0, 0, 0]
max = [1, 1, 1]
material = "grey"
"""
SMALL_BAKE = ["--dims", "2", "2", "2", "--face-size", "4", "--bounces", "1"]


def make_level_module():
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_level", SCENES / "make_level.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def dark_glb(path):
    """A grey tetrahedron in a glTF with no light and no emissive material."""
    ml = make_level_module()
    g = ml.GltfBuilder()
    grey = g.add_material("grey", (0.5, 0.5, 0.5, 1))
    pa, _ = g.add_positions(np.array([[0, 0, 0], [1, 0, 0], [0, 0, 1], [0, 1, 0]], np.float32))
    mesh = g.add_mesh("tetra", [(pa, g.add_indices([0, 1, 2, 0, 3, 1, 0, 2, 3, 1, 3, 2]), grey)])
    g.set_scene([g.add_node(mesh=mesh)])
    g.write_glb(path)


@pytest.mark.parametrize("extra", ["", '[[light]]\ntype = "point"\nposition = [2, 2, 2]\nintensity = 0\n'],
                         ids=["no-light", "light-of-zero-intensity"])
def test_toml_scene_that_emits_nothing_warns_once(tmp_path, capsys, extra):
    scene = write_scene(tmp_path, GREY_BOX + extra)
    out = tmp_path / "v.exr"
    assert cli.main(["bake", str(scene), "-o", str(out), *SMALL_BAKE]) == 0
    err = capsys.readouterr().err
    warned = [line for line in err.splitlines() if line.startswith("shgrid: warning:")]
    assert len(warned) == 1, err
    assert f"{scene}: nothing emits light" in warned[0] and "the volume will be black" in warned[0]
    assert "[sky] radiance = [1, 1, 1]" in warned[0]
    assert not ProbeVolume.load(out).coeffs.any()


def test_gltf_that_emits_nothing_warns_and_the_wrapping_it_suggests_works(tmp_path, capsys):
    dark_glb(tmp_path / "level.glb")
    assert cli.main(["bake", str(tmp_path / "level.glb"), "-o", str(tmp_path / "dark.exr"), *SMALL_BAKE]) == 0
    err = capsys.readouterr().err
    warned = [line for line in err.splitlines() if line.startswith("shgrid: warning:")]
    assert len(warned) == 1 and f"{tmp_path / 'level.glb'}: nothing emits light" in warned[0], err
    assert '[[object]] mesh = "level.glb" and [sky] radiance = [1, 1, 1]' in warned[0]
    assert not ProbeVolume.load(tmp_path / "dark.exr").coeffs.any()
    # What the warning says to do: a TOML scene around the glTF, with a sky.
    wrapped = write_scene(tmp_path, '[[object]]\nmesh = "level.glb"\n[sky]\nradiance = [1, 1, 1]\n', name="level.toml")
    with warnings.catch_warnings():
        warnings.simplefilter("error", ShgridWarning)
        scene = load_scene(wrapped)
        vol, _ = bake(scene, BakeSettings.from_scene(scene, face_size=4, bounces=1),
                      RunOptions(brick_probes=None))
    assert vol.coeffs[..., 0, :].max() > 0, "the sky lights the probes"
    assert [m.name for m in scene.materials] == ["level.glb/grey"], "the glTF's own material is kept"


def test_cli_no_relocate(tmp_path, capsys):
    # --no-relocate: a probe inside a closed box stays there (invalid), recorded in the settings.
    scene = write_scene(tmp_path, BOXED_PROBE)
    for flag, invalid, moved in (([], 0, 1), (["--no-relocate"], 1, 0)):
        out = tmp_path / "v.exr"
        assert cli.main(["bake", str(scene), "-o", str(out), "--face-size", "4", "--bounces", "1", "--force",
                         *flag]) == 0
        assert f"2 probes, {invalid} invalid, {moved} relocated" in capsys.readouterr().out
        vol = ProbeVolume.load(out)
        assert vol.meta["settings"]["relocate"] == (not flag) and vol.meta["relocated_probes"] == moved
        assert (vol.relocation is None) == bool(flag)


def test_noise_estimate_matches_the_spread_over_seeds(tmp_path):
    # meta.noise (half the spread of the two checkerboard half-sample estimates of each probe's
    # reflected light) against the noise measured directly: the spread of the indirect layer over
    # 8 seeds, in the lamp corner (tests/conftest.py).
    scene = load_scene(write_scene(tmp_path, LAMP_CORNER + """
[grid]
min = [-0.3, 0.3, -0.5]
max = [0.8, 0.9, 0.6]
dims = [3, 2, 3]
"""))
    ind, est = [], []
    for seed in range(8):
        vol, report = bake(scene, BakeSettings.from_scene(scene, face_size=8, bounces=4, seed=seed, visibility_size=0))
        ind.append(vol.indirect.reshape(-1, 27))
        est.append(vol.meta["noise"]["median"])
        assert vol.meta["noise"] == report.noise and report.noise["p90"] >= report.noise["median"] > 0
    ind = np.array(ind)
    measured = np.median(np.linalg.norm(ind.std(axis=0, ddof=1), axis=1) / np.linalg.norm(ind.mean(axis=0), axis=1))
    # 8 seeds estimate a spread to about ±25 % per probe, the median over 18 probes to about ±10 %.
    assert 0.75 < np.median(est) / measured < 1.33, (np.median(est), measured)
