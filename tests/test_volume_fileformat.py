"""The probe volume file (shgrid/volume/fileformat.py, CONVENTIONS §6): round trips, layout, refusals."""

import json

import numpy as np
import OpenEXR
import pytest

from shgrid.core.errors import ShgridError
from shgrid.io import exr
from shgrid.volume import SH_CHANNELS, ProbeVolume
from shgrid.volume.fileformat import header_values

from conftest import DATA, random_volume


@pytest.mark.parametrize("suffix", [".exr", ".npz"])
def test_save_load_roundtrip(suffix, tmp_path, rng):
    base = random_volume(rng)
    vol = ProbeVolume(base.coeffs, base.grid.bounds_min, base.grid.bounds_max, base.validity,
                      indirect=base.coeffs * 0.5, meta={"scene": "test", "bounces": 3})
    path = tmp_path / f"v{suffix}"
    vol.save(path)
    back = ProbeVolume.load(path)
    np.testing.assert_array_equal(back.coeffs, vol.coeffs)
    np.testing.assert_array_equal(back.validity, vol.validity)
    np.testing.assert_array_equal(back.indirect, vol.indirect)
    assert back.grid == vol.grid and back.meta == vol.meta


def test_exr_layout_follows_the_conventions(tmp_path, rng):
    vol = random_volume(rng, dims=(4, 3, 2))
    vol.save(tmp_path / "v.exr")
    with OpenEXR.File(str(tmp_path / "v.exr"), separate_channels=True) as f:
        h, ch = f.header(), f.channels()
        assert sorted(ch) == sorted(list(SH_CHANNELS) + ["validity.V"])
        assert ch["L00.R"].pixels.shape == (3 * 2, 4)            # nx wide, ny*nz tall
        # Slice k = 1, row j = 2, column i = 3 is probe (3, 2, 1); L1m1.G is coefficient 1, green.
        assert ch["L1m1.G"].pixels[1 * 3 + 2, 3] == vol.coeffs[1, 2, 3, 1, 1]
        assert h["shgrid_version"] == 1 and h["shgrid_sh_order"] == 2 and h["shgrid_basis"] == "rh2001-real-nocs"
        assert list(h["shgrid_dims"]) == [4, 3, 2]
        assert json.loads(h["shgrid_meta"]) == {}


def test_half_exr(tmp_path, rng):
    vol = random_volume(rng)
    vol.save(tmp_path / "h.exr", half=True)
    back = ProbeVolume.load(tmp_path / "h.exr")
    np.testing.assert_allclose(back.coeffs, vol.coeffs, rtol=1e-3, atol=1e-3)


def test_unknown_suffix(tmp_path, rng):
    with pytest.raises(ShgridError, match=r"v\.vol: a volume is saved as \.exr or \.npz, not '\.vol'"):
        random_volume(rng).save(tmp_path / "v.vol")


def _write_volume_exr(path, vol, drop=(), header=None):
    nz, ny, nx = vol.grid.shape
    rows = vol.coeffs.reshape(nz * ny, nx, 27)
    channels = {name: rows[..., i] for i, name in enumerate(SH_CHANNELS) if name not in drop}
    if "validity.V" not in drop:
        channels["validity.V"] = vol.validity.reshape(nz * ny, nx)
    h = header_values(vol.grid, vol.meta)
    h.update(header or {})
    exr.write_channels(str(path), channels, {k: v for k, v in h.items() if v is not None})


@pytest.mark.parametrize("change, pattern", [
    ({"drop": ("L21.G",)}, r"1 SH channel\(s\) missing \(L21\.G\)"),
    ({"drop": ("validity.V",)}, r"channel validity\.V is missing"),
    ({"header": {"shgrid_version": 7}}, r"volume version 7 is not supported .* upgrade shgrid"),
    ({"header": {"shgrid_dims": np.array([4, 4, 4], np.int32)}}, r"image is 5x12 but dims \(4, 4, 4\) need 4x16"),
    ({"header": {"shgrid_meta": "{not json"}}, r"shgrid_meta is not a JSON object"),
    ({"header": {"shgrid_basis": "three.js"}}, r"SH basis 'three\.js' order 2 is not shgrid's"),
    ({"header": {"shgrid_version": None}}, r"header attribute shgrid_version is missing; not a shgrid volume"),
    ({"header": {"shgrid_min": np.array([5, 5, 5], np.float32)}}, r"grid max\.x = 1\.0 is below min\.x = 5\.0"),
])
def test_bad_volume_files(change, pattern, tmp_path, rng):
    vol = random_volume(rng, dims=(5, 4, 3))
    path = tmp_path / "bad.exr"
    _write_volume_exr(path, vol, **change)
    with pytest.raises(ShgridError, match=pattern):
        ProbeVolume.load(path)


def test_damaged_and_foreign_files(tmp_path):
    for damaged in sorted((DATA / "openexr-images" / "damaged").iterdir()):
        with pytest.raises(ShgridError, match=r"cannot read OpenEXR file|not an OpenEXR|not a probe volume"):
            ProbeVolume.load(damaged)
    with pytest.raises(ShgridError, match=r"header attribute shgrid_version is missing"):
        ProbeVolume.load(DATA / "cbox_probe_mitsuba" / "px.exr")
    (tmp_path / "v.npz").write_bytes(b"junk")
    with pytest.raises(ShgridError, match=r"v\.npz: not a readable NumPy \.npz file"):
        ProbeVolume.load(tmp_path / "v.npz")
    (tmp_path / "v.vol").write_text("hello")
    with pytest.raises(ShgridError, match=r"v\.vol: not a probe volume \(neither OpenEXR nor \.npz\)"):
        ProbeVolume.load(tmp_path / "v.vol")
    with pytest.raises(ShgridError, match=r"none\.exr: no such file"):
        ProbeVolume.load(tmp_path / "none.exr")


def test_non_finite_and_inconsistent_npz(tmp_path, rng):
    vol = random_volume(rng, dims=(3, 2, 2))
    header = {k: np.asarray(v) for k, v in header_values(vol.grid, vol.meta).items()}
    bad = np.array(vol.coeffs)
    bad[0, 0, 0, 0, 0] = np.nan
    np.savez(tmp_path / "nan.npz", coeffs=bad, validity=vol.validity, **header)
    with pytest.raises(ShgridError, match=r"nan\.npz: 1 non-finite coefficients value\(s\); the file is damaged"):
        ProbeVolume.load(tmp_path / "nan.npz")
    np.savez(tmp_path / "v2.npz", coeffs=vol.coeffs, validity=np.full(vol.grid.shape, 2.0), **header)
    with pytest.raises(ShgridError, match=r"v2\.npz: validity must lie in \[0, 1\]"):
        ProbeVolume.load(tmp_path / "v2.npz")


@pytest.mark.parametrize("suffix, half", [(".exr", False), (".exr", True), (".npz", False)])
def test_relocation_layer_round_trip(suffix, half, tmp_path, rng):
    # The relocation. layer (CONVENTIONS §6): metres, float32 even in half files.
    base = random_volume(rng, dims=(4, 3, 2))
    offsets = rng.uniform(-0.45, 0.45, base.grid.shape + (3,)) * base.grid.spacing
    vol = ProbeVolume(base.coeffs, base.grid.bounds_min, base.grid.bounds_max, relocation=offsets)
    path = tmp_path / f"v{suffix}"
    vol.save(path, half=half)
    back = ProbeVolume.load(path)
    np.testing.assert_array_equal(back.relocation, offsets.astype(np.float32))
    np.testing.assert_allclose(back.probe_positions(), vol.grid.positions().reshape(-1, 3) + offsets.reshape(-1, 3),
                               atol=1e-6)
    if suffix == ".exr":
        with OpenEXR.File(str(path), separate_channels=True) as f:
            ch = f.channels()
            assert {"relocation.X", "relocation.Y", "relocation.Z"} <= set(ch)
            assert ch["relocation.Y"].pixels[1 * 3 + 2, 3] == np.float32(offsets[1, 2, 3, 1])


def test_relocation_refusals(tmp_path, rng):
    vol = random_volume(rng, dims=(3, 2, 2))
    far = np.zeros(vol.grid.shape + (3,))
    far[1, 0, 2, 0] = 0.6 * vol.grid.spacing[0]
    with pytest.raises(ShgridError, match=r"relocation offset of probe 8 .* leaves its cell: each component must be "
                                          r"at most half the spacing"):
        ProbeVolume(vol.coeffs, vol.grid.bounds_min, vol.grid.bounds_max, relocation=far)
    with pytest.raises(ShgridError, match=r"relocation has shape \(2, 2, 3\), expected \(2, 2, 3, 3\)"):
        ProbeVolume(vol.coeffs, vol.grid.bounds_min, vol.grid.bounds_max, relocation=np.zeros((2, 2, 3)))
    header = {k: np.asarray(v) for k, v in header_values(vol.grid, vol.meta).items()}
    np.savez(tmp_path / "r.npz", coeffs=vol.coeffs, validity=vol.validity, relocation=np.zeros((1, 3)), **header)
    with pytest.raises(ShgridError, match=r"r\.npz: relocation has shape \(1, 3\), need \(2, 2, 3, 3\)"):
        ProbeVolume.load(tmp_path / "r.npz")
    exr.write_channels(str(tmp_path / "r.exr"), {**{n: np.zeros((4, 3), np.float32) for n in SH_CHANNELS},
                                                  "validity.V": np.ones((4, 3), np.float32),
                                                  "relocation.X": np.zeros((4, 3), np.float32)},
                       header_values(vol.grid, vol.meta))
    with pytest.raises(ShgridError, match=r"r\.exr: relocation layer incomplete \(relocation\.Y, relocation\.Z missing\)"):
        ProbeVolume.load(tmp_path / "r.exr")
