"""The scene on the device (shgrid/trace/lighting.py): the tri_info and light records, defined once in
Python and handed to the kernels as -D constants."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from shgrid.scene import Light, load_scene
from shgrid.trace import lighting

SCENES = Path(__file__).resolve().parent.parent / "scenes"
WIDTHS = {"NORMAL": 3, "ALBEDO": 3, "EMISSION": 3, "AREA": 1, "PDF": 1,
          "KIND": 1, "POSITION": 3, "DIRECTION": 3, "INTENSITY": 3, "COS_INNER": 1, "COS_OUTER": 1}


@pytest.mark.parametrize("fields, floats", [(lighting.TRI_INFO, lighting.TRI_INFO_FLOATS),
                                            (lighting.LIGHT, lighting.LIGHT_FLOATS)], ids=["tri_info", "light"])
def test_record_fields_do_not_overlap_and_fit(fields, floats):
    used = np.zeros(floats, int)
    for name, offset in fields.items():
        used[offset:offset + WIDTHS[name]] += 1
    assert used.max() == 1 and offset + WIDTHS[name] <= floats, fields


def test_defines_name_every_field_and_light_kind():
    d = lighting.layout_defines()
    assert d["TRI_INFO_FLOATS"] == lighting.TRI_INFO_FLOATS and d["LIGHT_FLOATS"] == lighting.LIGHT_FLOATS
    assert all(d[f"TRI_{k}"] == v for k, v in lighting.TRI_INFO.items())
    assert all(d[f"LIGHT_{k}"] == v for k, v in lighting.LIGHT.items())
    assert (d["LIGHT_POINT"], d["LIGHT_SPOT"], d["LIGHT_DIRECTIONAL"]) == (0, 1, 2)


def test_records_hold_the_scene_where_the_layout_says():
    scene = load_scene(SCENES / "cornell_box.toml")
    spot = Light("spot", np.array([1.0, 2.0, 3.0]), np.array([0.0, -1.0, 0.0]), np.array([4.0, 5.0, 6.0]), 10.0, 30.0)
    lit = lighting.SceneLighting(scene)
    tris, info, emissive, n_emissive, cdf, lights, n_lights, sky = lighting.scene_arrays(
        dataclasses.replace(scene, lights=(spot,)))
    n, a, e = lighting.TRI_INFO["NORMAL"], lighting.TRI_INFO["ALBEDO"], lighting.TRI_INFO["EMISSION"]
    np.testing.assert_allclose(info[:, n:n + 3], scene.tri_normals(), atol=1e-6)
    albedo = np.array([m.albedo for m in scene.materials])[scene.tri_material]
    np.testing.assert_allclose(info[:, a:a + 3], albedo, atol=1e-7)
    assert (info[emissive[:n_emissive], e:e + 3] > 0).all() and (info[emissive[:n_emissive], lighting.TRI_INFO["PDF"]] > 0).all()
    L, p, d, s = lighting.LIGHT, lighting.LIGHT["POSITION"], lighting.LIGHT["DIRECTION"], lighting.LIGHT["INTENSITY"]
    assert lights[0, L["KIND"]] == lighting.LIGHT_KINDS["spot"]
    np.testing.assert_array_equal(lights[0, p:p + 3], [1, 2, 3])
    np.testing.assert_array_equal(lights[0, d:d + 3], [0, -1, 0])
    np.testing.assert_array_equal(lights[0, s:s + 3], [4, 5, 6])
    np.testing.assert_allclose(lights[0, [L["COS_INNER"], L["COS_OUTER"]]], np.cos(np.radians([10, 30])), rtol=1e-6)
    assert lit.defines(4)["TRI_PDF"] == lighting.TRI_INFO["PDF"]


def lamps(tmp_path, count, material_extra=""):
    """A scene of ``count`` emissive quads (2 triangles each) over a floor."""
    from conftest import write_scene

    body = f'[[material]]\nname = "lamp"\nalbedo = [0, 0, 0]\nemission = [1, 1, 1]\n{material_extra}\n'
    body += '[[material]]\nname = "grey"\nalbedo = [0.5, 0.5, 0.5]\n'
    body += '[[object]]\nshape = "quad"\ncorner = [-5, 0, 5]\nedge1 = [10, 0, 0]\nedge2 = [0, 0, -10]\nmaterial = "grey"\n'
    for k in range(count):
        body += (f'[[object]]\nshape = "quad"\ncorner = [{k * 0.3}, 2, 0.1]\nedge1 = [0, 0, -0.1]\n'
                 f'edge2 = [0.1, 0, 0]\nmaterial = "lamp"\n')
    return load_scene(write_scene(tmp_path, body, name=f"lamps{count}.toml"))


def test_emitters_taken_whole_only_where_the_closed_form_holds(tmp_path):
    # Few uniform front-only emitters: whole (EMITTERS_WHOLE=1 for queries, never for the bake);
    # too many triangles or both sides shining: MIS. (Holes and emission textures: the rule's
    # uniform_emitter, whose alpha test is the per-hit path's own.)
    few = lamps(tmp_path, lighting.WHOLE_EMITTERS_MAX // 2)
    assert lighting.whole_emitters(few, np.flatnonzero(few.tri_material == 0))
    lit = lighting.SceneLighting(few)
    assert lit.whole and lit.defines(4, whole=True)["EMITTERS_WHOLE"] == 1 and lit.defines(4)["EMITTERS_WHOLE"] == 0
    many = lamps(tmp_path, lighting.WHOLE_EMITTERS_MAX // 2 + 1)
    assert not lighting.SceneLighting(many).whole
    assert not lighting.SceneLighting(lamps(tmp_path, 1, "double_sided = true")).whole
    assert lighting.SceneLighting(lamps(tmp_path, 1, 'alpha_mode = "BLEND"')).whole   # alpha 1: no holes
    assert lighting.SceneLighting(load_scene(SCENES / "cornell_box.toml")).whole
