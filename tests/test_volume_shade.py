"""Shading meshes (shgrid/volume/shade.py, ``shgrid shade``): any mesh with one albedo, a glTF
with its own materials per vertex."""

import base64
import json

import numpy as np
import pytest

from shgrid import cli, load_scene
from shgrid.core.errors import ShgridError
from shgrid.volume import ProbeVolume, QueryOptions, shade_mesh

from conftest import DATA, file_size_limit, make_level_module, random_volume

TRUCK = DATA / "gltf-samples" / "CesiumMilkTruck" / "CesiumMilkTruck.gltf"
BOX_COLORS = DATA / "gltf-samples" / "BoxVertexColors" / "BoxVertexColors.gltf"
# radiosity / irradiance against ρ: both float32 outputs of a float64 product, a few ulps.
RTOL_RHO = 1e-6
# Output positions (float32) against the Scene's (float32, from float64 world transforms).
ATOL_POSITION = 1e-6


def sky_volume(path):
    c = np.zeros((2, 2, 2, 9, 3))
    c[..., 0, :] = 2 * np.sqrt(np.pi)
    c[..., 1, :] = 1.0  # L1-1: brighter toward +y
    vol = ProbeVolume(c, (-1, -1, -1), (1, 1, 1))
    vol.save(path)
    return vol


@pytest.mark.parametrize("suffix", [".vtp", ".ply"])
def test_cli_shade(suffix, tmp_path, capsys):
    import pyvista as pv

    sky_volume(tmp_path / "v.exr")
    pv.Sphere(radius=0.5).save(tmp_path / "s.stl")  # STL: no normals, computed
    out = tmp_path / f"shaded{suffix}"
    assert cli.main(["shade", str(tmp_path / "v.exr"), str(tmp_path / "s.stl"), "-o", str(out),
                     "--albedo", "0.5", "0.5", "0.5"]) == 0
    if suffix == ".vtp":
        m = pv.read(out)
        e = np.asarray(m.point_data["irradiance"])
        np.testing.assert_allclose(m.point_data["radiance"], e * 0.5 / np.pi, rtol=1e-6)
        top = np.asarray(m.points)[:, 1] > 0.45
        bottom = np.asarray(m.points)[:, 1] < -0.45
        assert e[top, 0].mean() > e[bottom, 0].mean() + 1.0
    else:
        head = out.read_bytes().split(b"end_header")[0].decode()
        for prop in ("irradiance_r", "radiosity_g", "radiance_b", "nx", "red"):
            assert f"property float {prop}" in head or f"property uchar {prop}" in head, prop


def test_shade_options_as_object_or_keywords(tmp_path):
    import pyvista as pv

    vol = sky_volume(tmp_path / "v.exr")
    pv.Sphere(radius=0.5).save(tmp_path / "s.vtp")
    shade_mesh(vol, tmp_path / "s.vtp", tmp_path / "a.vtp", options=QueryOptions(window="hann", normal_offset=0.0))
    shade_mesh(vol, tmp_path / "s.vtp", tmp_path / "b.vtp", window="hann", normal_offset=0.0)
    a, b = pv.read(tmp_path / "a.vtp"), pv.read(tmp_path / "b.vtp")
    np.testing.assert_array_equal(a.point_data["irradiance"], b.point_data["irradiance"])
    with pytest.raises(ShgridError, match=r"leave the query's quantity at irradiance, not 'radiance'"):
        shade_mesh(vol, tmp_path / "s.vtp", tmp_path / "c.vtp", options=QueryOptions(quantity="radiance", albedo=(1, 1, 1)))


def test_cli_shade_errors(tmp_path, rng, capfd, caplog):
    path = tmp_path / "vol.exr"
    random_volume(rng).save(path)
    assert cli.main(["shade", str(path), str(tmp_path / "none.obj"), "-o", str(tmp_path / "o.vtp")]) == 2
    assert "none.obj: no such file" in capfd.readouterr().err
    (tmp_path / "m.obj").write_text("v 0 0 0\n")
    assert cli.main(["shade", str(path), str(tmp_path / "m.obj"), "-o", str(tmp_path / "o.stl")]) == 2
    assert "unknown mesh output type '.stl'; use .vtp or .ply" in capfd.readouterr().err
    # A damaged mesh: one line, and nothing from VTK (neither on the stderr descriptor nor logged).
    (tmp_path / "junk.vtp").write_text("not xml at all")
    assert cli.main(["shade", str(path), str(tmp_path / "junk.vtp"), "-o", str(tmp_path / "o.vtp")]) == 2
    captured = capfd.readouterr()
    assert captured.out == "" and len(captured.err.strip().splitlines()) == 1, captured.err
    assert "junk.vtp:" in captured.err and not caplog.records, (captured.err, caplog.records)


# --- glTF meshes: their own materials ---------------------------------------------------------


def uniform_volume(path, lo=(-3, -1, -2), hi=(3, 3, 2)):
    """A constant unit radiance everywhere: E = π on every surface, whatever its normal."""
    c = np.zeros((2, 2, 2, 9, 3))
    c[..., 0, :] = 2 * np.sqrt(np.pi)  # L00 of radiance 1
    ProbeVolume(c, lo, hi).save(path)
    return str(path)


def shade_vtp(tmp_path, mesh, *extra):
    import pyvista as pv

    out = tmp_path / "shaded.vtp"
    assert cli.main(["shade", uniform_volume(tmp_path / "u.exr"), str(mesh), "-o", str(out), *extra]) == 0
    m = pv.read(out)
    e = np.asarray(m.point_data["irradiance"], np.float64)
    np.testing.assert_allclose(e, np.pi, rtol=RTOL_RHO)
    rho = np.asarray(m.point_data["radiosity"], np.float64) / e
    np.testing.assert_allclose(np.asarray(m.point_data["radiance"]) * np.pi, m.point_data["radiosity"], rtol=RTOL_RHO)
    return m, rho


def expected_albedo(scene) -> np.ndarray:
    """ρ (3 T, 3) at every triangle corner from the Scene's materials, UVs and vertex colours."""
    out = np.full((scene.triangle_count, 3, 3), np.nan)
    for i, m in enumerate(scene.materials):
        rows = scene.tri_material == i
        n = 3 * int(rows.sum())
        uv = None if scene.tri_uv is None else scene.tri_uv[rows].reshape(n, -1, 2)
        color = np.ones((n, 4)) if scene.tri_color is None else scene.tri_color[rows].reshape(n, 4)
        out[rows] = m.evaluate(uv, color)[0].reshape(-1, 3, 3)
    return out.reshape(-1, 3)


def test_gltf_is_shaded_with_its_textures_per_triangle_corner(tmp_path, capsys):
    m, rho = shade_vtp(tmp_path, TRUCK)
    scene = load_scene(TRUCK)
    assert "3 per triangle, albedo from the glTF's materials" in capsys.readouterr().out
    # Unshared: point 3t + k is corner k of triangle t.
    assert m.n_points == 3 * scene.triangle_count and m.n_cells == scene.triangle_count
    np.testing.assert_allclose(m.points, scene.triangles.reshape(-1, 3), atol=ATOL_POSITION)
    np.testing.assert_array_equal(m.faces.reshape(-1, 4)[:, 1:], np.arange(m.n_points).reshape(-1, 3))
    np.testing.assert_allclose(rho, expected_albedo(scene), rtol=RTOL_RHO, atol=1e-7)
    # What the truck's README shows: dark tyres, a bright (white) body, from one texture atlas.
    names = [mat.name for mat in scene.materials]
    corner_material = np.repeat(scene.tri_material, 3)
    tyres, body = rho[corner_material == names.index("wheels")], rho[corner_material == names.index("truck")]
    assert tyres.mean() < 0.05 and body.mean() > 0.3, (tyres.mean(), body.mean())
    assert (body.min(axis=1) > 0.9).mean() > 0.2, "white paint"
    # A vertex of two triangles at a texture seam keeps each triangle's own texel: the same
    # position carries different albedos.
    keys = [tuple(p) for p in np.round(np.asarray(m.points), 6)]
    by_position = {}
    for k, r in zip(keys, rho):
        by_position.setdefault(k, []).append(r)
    assert any(np.ptp(np.array(v), axis=0).max() > 0.1 for v in by_position.values()), "no seam was shaded apart"


def test_gltf_vertex_colours_multiply_the_albedo(tmp_path):
    import pyvista as pv

    m, rho = shade_vtp(tmp_path, BOX_COLORS)
    np.testing.assert_allclose(rho, expected_albedo(load_scene(BOX_COLORS)), rtol=RTOL_RHO)
    # Independently of shgrid's reader: VTK's COLOR_0 at the same corner of the same face, times
    # the albedo factor (1 − metallic 0.1) × baseColorFactor 0.8.
    vtk_box = pv.read(BOX_COLORS).combine()
    color = np.asarray(vtk_box.point_data["COLOR_0"], np.float64)[:, :3]
    faces = vtk_box.cells.reshape(-1, 4)[:, 1:]
    corner_colour = {}
    for f in faces:
        key = frozenset(tuple(np.round(vtk_box.points[i], 6)) for i in f)
        corner_colour[key] = {tuple(np.round(vtk_box.points[i], 6)): color[i] for i in f}
    pts = np.round(np.asarray(m.points), 6)
    expected = np.array([corner_colour[frozenset(map(tuple, pts[3 * t:3 * t + 3]))][tuple(p)]
                         for t in range(m.n_cells) for p in pts[3 * t:3 * t + 3]])
    np.testing.assert_allclose(rho, 0.9 * 0.8 * expected, rtol=1e-5, atol=1e-7)  # factors stored as float32
    assert len({tuple(r) for r in np.round(rho, 4)}) == 7, "the box's 8 corners have 7 different colours"


def test_albedo_given_wins_over_the_gltf_materials(tmp_path, capsys):
    m, rho = shade_vtp(tmp_path, TRUCK, "--albedo", "0.5", "0.25", "1")
    assert "albedo from --albedo" in capsys.readouterr().out
    np.testing.assert_allclose(rho, np.broadcast_to([0.5, 0.25, 1.0], rho.shape), rtol=RTOL_RHO)
    assert m.n_points == 3 * load_scene(TRUCK).triangle_count, "the same unshared mesh"


def test_cli_shade_help_says_albedo_wins(capsys):
    with pytest.raises(SystemExit):
        cli.main(["shade", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "wins over a glTF's materials" in text and "0.8 0.8 0.8 for other meshes" in text


def two_material_quad(folder, normals: bool) -> str:
    """A unit quad in z = 0, two triangles sharing vertices 0 and 2 in two primitives (red, blue
    materials); the second primitive has NORMAL (0, 0, 1) when ``normals``, the first never."""
    pos = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], "<f4")
    nrm = np.tile(np.array([0, 0, 1], "<f4"), (4, 1))
    idx = np.array([0, 1, 2, 0, 2, 3], "<u2")
    blob = pos.tobytes() + nrm.tobytes() + idx.tobytes()
    views = [{"buffer": 0, "byteOffset": 0, "byteLength": 48}, {"buffer": 0, "byteOffset": 48, "byteLength": 48},
             {"buffer": 0, "byteOffset": 96, "byteLength": 6}, {"buffer": 0, "byteOffset": 102, "byteLength": 6}]
    accessors = [{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3", "min": [0, 0, 0],
                  "max": [1, 1, 0]},
                 {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC3"},
                 {"bufferView": 2, "componentType": 5123, "count": 3, "type": "SCALAR"},
                 {"bufferView": 3, "componentType": 5123, "count": 3, "type": "SCALAR"}]
    second = {"POSITION": 0, "NORMAL": 1} if normals else {"POSITION": 0}
    doc = {
        "asset": {"version": "2.0"},
        "buffers": [{"byteLength": len(blob),
                     "uri": "data:application/octet-stream;base64," + base64.b64encode(blob).decode()}],
        "bufferViews": views, "accessors": accessors,
        "materials": [{"name": "red", "pbrMetallicRoughness": {"baseColorFactor": [0.9, 0.1, 0.1, 1], "metallicFactor": 0}},
                      {"name": "blue", "pbrMetallicRoughness": {"baseColorFactor": [0.1, 0.1, 0.9, 1], "metallicFactor": 0}}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 2, "material": 0},
                                   {"attributes": second, "indices": 3, "material": 1}]}],
        "nodes": [{"mesh": 0, "rotation": [-np.sqrt(0.5), 0, 0, np.sqrt(0.5)]}],  # -90° about x: z = 0 → y = 0, up +Y
        "scenes": [{"nodes": [0]}], "scene": 0,
    }
    path = folder / "quad.gltf"
    path.write_text(json.dumps(doc))
    return path


@pytest.mark.parametrize("normals", [False, True])
def test_a_vertex_two_materials_share_is_shaded_once_per_material(normals, tmp_path):
    m, rho = shade_vtp(tmp_path, two_material_quad(tmp_path, normals))
    assert m.n_points == 6
    np.testing.assert_allclose(rho[:3], np.tile([0.9, 0.1, 0.1], (3, 1)), rtol=RTOL_RHO)  # not averaged
    np.testing.assert_allclose(rho[3:], np.tile([0.1, 0.1, 0.9], (3, 1)), rtol=RTOL_RHO)
    # The shared vertices (quad corners 0 and 2) are two points each, at one position.
    np.testing.assert_array_equal(m.points[0], m.points[3])
    np.testing.assert_array_equal(m.points[2], m.points[4])
    # NORMAL, turned with the node, or (the first primitive has none) the face normal: +Y both.
    np.testing.assert_allclose(m.point_data["Normals"], np.tile([0, 1, 0], (6, 1)), atol=1e-6)


def test_gltf_normals_not_finite_or_missing_are_warned_and_replaced(tmp_path, capfd):
    import pyvista as pv

    g = make_level_module().GltfBuilder()
    # Front face up (+Y): one corner's NORMAL is NaN. Then a degenerate triangle without NORMAL.
    pa, na = g.add_positions([[0, 0, 0], [1, 0, 0], [0, 0, -1]], [[0, 1, 0], [np.nan, 0, 0], [0, 1, 0]])
    flat, _ = g.add_positions([[0, 0, 0], [1, 0, 0], [2, 0, 0]])
    g.set_scene([g.add_node(mesh=g.add_mesh("m", [(pa, None, None, na), (flat, None, None)]))])
    path = tmp_path / "n.gltf"
    g.write_gltf(path)
    out = tmp_path / "n.vtp"
    assert cli.main(["shade", uniform_volume(tmp_path / "u.exr"), str(path), "-o", str(out)]) == 0
    warned = [line for line in capfd.readouterr().err.splitlines() if "warning" in line]
    assert warned == [f"shgrid: warning: {path}: 1 vertex normals (NORMAL) are not finite; shaded with their "
                      "triangles' face normals",
                      f"shgrid: warning: {path}: 3 vertices of degenerate triangles have no normal; shaded as +Y"]
    np.testing.assert_allclose(pv.read(out).point_data["Normals"], np.tile([0, 1, 0], (6, 1)), atol=1e-7)


def test_gltf_shade_refuses_a_file_without_triangles(tmp_path, capfd):
    path = tmp_path / "empty.gltf"
    path.write_text(json.dumps({"asset": {"version": "2.0"}, "scenes": [{"nodes": []}], "scene": 0}))
    assert cli.main(["shade", uniform_volume(tmp_path / "u.exr"), str(path), "-o", str(tmp_path / "o.vtp")]) == 2
    assert "empty.gltf: the glTF's scene has no triangles to shade" in capfd.readouterr().err


@pytest.mark.parametrize("suffix", [".vtp", ".ply"])
def test_a_shaded_mesh_past_the_file_size_limit_is_one_line(suffix, tmp_path, capsys):
    # VTK's own XML writer crashed the process (SIGSEGV) when its write failed; .vtp is now written
    # by Python, with the bytes mesh.save gives.
    import os

    import pyvista as pv

    vol = sky_volume(tmp_path / "v.exr")
    sphere = pv.Sphere(radius=0.5, theta_resolution=60, phi_resolution=60)
    sphere.save(tmp_path / "s.stl")
    out = tmp_path / f"shaded{suffix}"
    shade_mesh(vol, tmp_path / "s.stl", out)
    if suffix == ".vtp":
        shaded = pv.read(out)
        shaded.save(tmp_path / "again.vtp")
        assert (tmp_path / "again.vtp").read_bytes() == out.read_bytes()
        (tmp_path / "again.vtp").unlink()
    previous = out.read_bytes()
    capsys.readouterr()
    with file_size_limit(8192):
        code = cli.main(["shade", str(tmp_path / "v.exr"), str(tmp_path / "s.stl"), "-o", str(out), "--force"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "\n" not in err, err
    assert err.startswith(f"shgrid: error: {out}: file too large for this process's file-size limit: it needs about "), err
    assert out.read_bytes() == previous and sorted(os.listdir(tmp_path)) == ["s.stl", f"shaded{suffix}", "v.exr"]
