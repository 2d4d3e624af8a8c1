"""The probe field (shgrid.view.field): a sphere per probe, lit by that probe alone; its picture."""

import numpy as np
import pytest
from PIL import Image

from shgrid import ProbeVolume
from shgrid.core import sh
from shgrid.core.errors import ShgridError
from shgrid.view import field
from shgrid.view.offscreen import render_image
from shgrid.view.plotter import frame
from shgrid.view.tonemap import to_display
from view_support import (ATOL_F32, ATOL_U8, REFERENCES, compare_with_reference, cornell,  # noqa: F401
                          fresh_plotter, images_match, plotter, synthetic_volume)


def _glyph_sides(mesh, flat, axis, cos=0.7):
    """Mean linear colour and mean uint8 colour of probe ``flat``'s vertices facing +axis and −axis."""
    on = np.asarray(mesh.point_data["probe"]) == flat
    n = np.asarray(mesh.point_data["Normals"])[on]
    lin = np.asarray(mesh.point_data["radiance"])[on]
    u8 = np.asarray(mesh.point_data["colour"])[on].astype(float)
    plus, minus = n[:, axis] > cos, n[:, axis] < -cos
    return (lin[plus].mean(0), lin[minus].mean(0)), (u8[plus].mean(0), u8[minus].mean(0))


def test_cornell_spheres_redder_toward_red_wall(plotter, cornell):
    # The red wall stands at x = 0.556 (+x), the green one at x = 0 (−x).
    _, vol = cornell
    added = field.add_probe_field(plotter, vol)
    mesh = added.meshes["glyphs"]
    probes = np.unique(mesh.point_data["probe"])
    assert len(probes) == int((vol.validity.reshape(-1) > 0).sum())
    for flat in probes:
        (lp, lm), (up, um) = _glyph_sides(mesh, flat, axis=0)
        # Chromaticity, not brightness: the red-facing side has the larger red share, the other the green.
        assert lp[0] / lp.sum() > lm[0] / lm.sum(), f"probe {flat}: +x side {lp} not redder than -x side {lm}"
        assert lm[1] / lm.sum() > lp[1] / lp.sum(), f"probe {flat}: -x side {lm} not greener than +x side {lp}"
        assert up[0] / up.sum() > um[0] / um.sum(), f"probe {flat}: displayed colours disagree ({up} vs {um})"


def test_glyph_colours_are_the_probes_own_irradiance(plotter):
    vol = synthetic_volume()
    added = field.add_probe_field(plotter, vol, exposure=0.5, tonemap="reinhard")
    mesh = added.meshes["glyphs"]
    flat = np.asarray(mesh.point_data["probe"])
    n = np.asarray(mesh.point_data["Normals"], dtype=np.float64)
    expect = sh.irradiance_sum(vol.coeffs.reshape(-1, 9, 3)[flat], n) / np.pi  # white ball: E/π
    np.testing.assert_allclose(mesh.point_data["radiance"], expect, atol=ATOL_F32, rtol=1e-5)
    shown = to_display(expect, 0.5, "reinhard").astype(int)
    assert np.abs(np.asarray(mesh.point_data["colour"], int) - shown).max() <= ATOL_U8
    # The spheres stand at the probes, one radius out.
    centres = vol.grid.positions().reshape(-1, 3)[flat]
    r = np.linalg.norm(np.asarray(mesh.points) - centres, axis=1)
    np.testing.assert_allclose(r, 0.25 * 0.5, rtol=1e-5)
    assert "W/(sr·m²)" in next(iter(plotter.scalar_bars.keys()))


def test_invalid_probe_styles(plotter):
    vol = synthetic_volume(invalid=[(1, 1, 1)])
    bad = int(vol.grid.flat_index(1, 1, 1))
    cross = field.add_probe_field(plotter, vol, invalid_style="cross")
    assert bad not in set(np.asarray(cross.meshes["glyphs"].point_data["probe"]).tolist())
    marks = cross.meshes["invalid"]
    assert set(np.asarray(marks.cell_data["probe"]).tolist()) == {bad}
    colours = {tuple(c) for c in np.asarray(marks.cell_data["colour"]).tolist()}
    assert colours == {tuple(int(round(255 * v)) for v in field.INVALID_GREY),
                       tuple(int(round(255 * v)) for v in field.INVALID_RED)}
    assert cross.actors["invalid"].prop.style.lower() == "wireframe"
    assert cross.actors["invalid"].prop.lighting is False

    shaded = field.add_probe_field(plotter, vol, invalid_style="shaded")
    assert bad in set(np.asarray(shaded.meshes["glyphs"].point_data["probe"]).tolist())
    assert shaded.meshes["invalid"].n_cells == 3, "shaded: only the red cross is added"
    hidden = field.add_probe_field(plotter, vol, invalid_style="hidden")
    assert "invalid" not in hidden.actors
    assert bad not in set(np.asarray(hidden.meshes["glyphs"].point_data["probe"]).tolist())
    with pytest.raises(ShgridError, match="unknown invalid-probe style 'red'"):
        field.add_probe_field(plotter, vol, invalid_style="red")


def test_field_subsample_and_big_grid_is_one_mesh(plotter):
    rng = np.random.default_rng(7)
    c = rng.standard_normal((32, 32, 32, 9, 3)).astype(np.float32) * 0.1
    vol = ProbeVolume(c, (0, 0, 0), (31, 31, 31))
    added = field.add_probe_field(plotter, vol, scalar_bar=False)
    mesh = added.meshes["glyphs"]
    assert len(added.actors) == 1 and mesh.n_points == 32 ** 3 * 42, "32³ probes: one actor of 42-vertex spheres"
    half = field.add_probe_field(plotter, vol, subsample=2, scalar_bar=False)
    assert len(np.unique(half.meshes["glyphs"].point_data["probe"])) == 16 ** 3
    with pytest.raises(ShgridError, match="subsample must be a whole number >= 1"):
        field.add_probe_field(plotter, vol, subsample=0)


# --- image regression -------------------------------------------------------------------------


def _field_picture(p, exposure=0.0):
    vol = synthetic_volume(invalid=[(0, 2, 0)])
    field.add_probe_field(p, vol, exposure=exposure, scalar_bar=False)
    frame(p, (-0.2, -0.2, -0.2), (1.2, 1.2, 1.2), (0.3, 0.45, -1.0))
    return render_image(p)


def test_image_field(plotter, tmp_path):
    compare_with_reference(_field_picture(plotter), "field", tmp_path)


def test_image_comparison_catches_regressions(plotter):
    """A third of a stop, red and blue swapped, or the view nudged by 2 % must all fail."""
    ref_path = REFERENCES / "field.png"
    assert ref_path.is_file(), f"{ref_path} is missing; run with SHGRID_UPDATE_VIZ_REFERENCES=1 to create it"
    ref = np.asarray(Image.open(ref_path).convert("RGB"))
    assert images_match(_field_picture(plotter), ref)[0], "the unchanged picture must match"

    p = fresh_plotter()
    brighter = _field_picture(p, exposure=1 / 3)
    p.close()
    assert not images_match(brighter, ref)[0], "a third of a stop brighter passed"
    assert not images_match(_field_picture(plotter)[..., ::-1].copy(), ref)[0], "red and blue swapped passed"
    p = fresh_plotter()
    _field_picture(p)
    p.camera.Azimuth(2.0)
    moved = render_image(p)
    p.close()
    assert not images_match(moved, ref)[0], "a view turned by 2 degrees passed"


def test_relocated_probes_drawn_where_they_stand(plotter):
    base = synthetic_volume(invalid=[(1, 1, 1)])
    r = np.zeros(base.grid.shape + (3,))
    r[0, 1, 2] = (0.2, 0.0, -0.1)      # probe (2, 1, 0), valid
    r[1, 1, 1] = (0.0, 0.15, 0.0)      # probe (1, 1, 1), invalid: its cross moves with it
    vol = ProbeVolume(base.coeffs, base.grid.bounds_min, base.grid.bounds_max, base.validity, relocation=r)
    moved, bad = int(vol.grid.flat_index(2, 1, 0)), int(vol.grid.flat_index(1, 1, 1))
    added = field.add_probe_field(plotter, vol)
    glyphs = added.meshes["glyphs"]
    mine = np.asarray(glyphs.point_data["probe"]) == moved
    centre = np.asarray(glyphs.points)[mine].mean(axis=0)
    np.testing.assert_allclose(centre, vol.grid.positions()[0, 1, 2] + r[0, 1, 2], atol=1e-5)
    lines = added.meshes["relocation"]
    assert sorted(np.asarray(lines.cell_data["probe"]).tolist()) == sorted([moved, bad])
    ends = np.asarray(lines.points).reshape(-1, 2, 3)[np.asarray(lines.cell_data["probe"]) == moved][0]
    np.testing.assert_allclose(ends, [vol.grid.positions()[0, 1, 2], vol.grid.positions()[0, 1, 2] + r[0, 1, 2]],
                               atol=1e-6)
    assert {tuple(c) for c in np.asarray(lines.cell_data["colour"]).tolist()} == \
        {tuple(int(round(255 * v)) for v in field.RELOCATED_YELLOW)}
    marks = added.meshes["invalid"]
    np.testing.assert_allclose(np.asarray(marks.points).mean(axis=0), vol.grid.positions()[1, 1, 1] + r[1, 1, 1],
                               atol=1e-5)
    assert "relocation" not in field.add_probe_field(plotter, base).meshes
    hidden = field.add_probe_field(plotter, vol, invalid_style="hidden")
    assert np.asarray(hidden.meshes["relocation"].cell_data["probe"]).tolist() == [moved]
