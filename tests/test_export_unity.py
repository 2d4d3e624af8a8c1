"""Unity exports (shgrid/export/unity.py): SphericalHarmonicsL2 read back through Unity's own packing and
ShadeSH9 (each function cites it) give shgrid's E/π in Unity's frame."""

import json

import numpy as np
import pytest

from shgrid.core import sh
from shgrid.volume import ProbeVolume
from shgrid.export import export

from conftest import RTOL_EXPORT, assert_relative, positive_volume, random_unit


# shgrid → Unity frame for each --mirror, as docs/exports.md states them (written out, not imported).
UNITY_FRAMES = {"z": np.diag([1.0, 1.0, -1.0]), "x": np.diag([-1.0, 1.0, 1.0])}


def unity_shader_constants(sh27):
    """SphericalHarmonicsL2 → unity_SHAr…unity_SHC, as Unity's own code packs them
    (com.unity.rendering.hybrid, Unity.Rendering.Hybrid/Probes/SHProperties.cs GetSHA/GetSHB/GetSHC;
    the same in SRP core): SHA = (sh[c,3], sh[c,1], sh[c,2], sh[c,0] − sh[c,6]),
    SHB = (sh[c,4], sh[c,5], 3·sh[c,6], sh[c,7]), SHC = (sh[0,8], sh[1,8], sh[2,8], 1)."""
    s = np.asarray(sh27).reshape(-1, 3, 9)  # [probe][rgb][i]
    sha = np.stack([s[..., 3], s[..., 1], s[..., 2], s[..., 0] - s[..., 6]], axis=-1)  # (P, 3, 4)
    shb = np.stack([s[..., 4], s[..., 5], 3.0 * s[..., 6], s[..., 7]], axis=-1)
    shc = s[..., 8]  # (P, 3)
    return sha, shb, shc


def shade_sh9(sha, shb, shc, normal):
    """UnityCG.cginc ShadeSH9 = SHEvalLinearL0L1 + SHEvalLinearL2 (linear colour space):
    dot(unity_SHA*, (n, 1)) + dot(unity_SHB*, n.xyzz * n.yzzx) + unity_SHC.rgb · (x² − y²)."""
    n4 = np.concatenate([normal, np.ones(normal.shape[:-1] + (1,))], axis=-1)
    vb = normal[..., [0, 1, 2, 2]] * normal[..., [1, 2, 2, 0]]
    vc = normal[..., 0] ** 2 - normal[..., 1] ** 2
    return (np.einsum("...cj,...j->...c", sha, n4) + np.einsum("...cj,...j->...c", shb, vb)
            + shc * vc[..., None])


@pytest.mark.parametrize("mirror", ["z", "x"])
def test_unity_round_trip(mirror, rng, tmp_path):
    vol = positive_volume(rng, (3, 2, 4))
    out = tmp_path / "probes.json"
    export(vol, "unity", out, mirror=mirror)
    frame = UNITY_FRAMES[mirror]
    with open(out) as f:
        doc = json.load(f)
    assert doc["type"] == "UnityEngine.Rendering.SphericalHarmonicsL2" and doc["dims"] == [3, 2, 4]
    assert doc["mirror"] == mirror
    probes = doc["probes"]
    assert len(probes) == vol.grid.count
    nx, ny, _ = vol.grid.dims
    ours_pos = vol.grid.positions().reshape(-1, 3)
    n = random_unit(rng, 500)
    for flat, p in enumerate(probes):
        i, j, k = p["index"]
        assert flat == i + nx * (j + ny * k)
        np.testing.assert_allclose(p["position"], frame @ ours_pos[flat], atol=1e-12)
        sha, shb, shc = unity_shader_constants(p["sh"])
        # ShadeSH9 gives E/π at the Unity-frame normal (Unity manual, LightProbes-TechnicalInformation:
        # Sloan's "Stupid SH Tricks" A10 reconstruction, the cosine lobe over π folded in).
        got = np.pi * shade_sh9(sha[0], shb[0], shc[0], n @ frame.T)
        assert_relative(got, sh.irradiance_sum(vol.coeffs[k, j, i], n), RTOL_EXPORT,
                        f"unity mirror {mirror} probe {i} {j} {k}")
    lo, hi = np.array(doc["bounds_min"]), np.array(doc["bounds_max"])
    corners = np.array([vol.grid.bounds_min, vol.grid.bounds_max]) @ frame.T
    np.testing.assert_allclose(lo, corners.min(axis=0))
    np.testing.assert_allclose(hi, corners.max(axis=0))


def test_unity_constant_sky_is_the_ambient_colour(tmp_path):
    # Oracle independent of the constants: a constant sky of radiance L lights a Unity surface like a
    # flat ambient colour L (SphericalHarmonicsL2.AddAmbientLight(L) adds L to sh[c, 0]; ShadeSH9 = L).
    L = np.array([0.25, 0.5, 2.0])
    c = np.zeros((2, 2, 2, 9, 3))
    c[..., 0, :] = 2.0 * np.sqrt(np.pi) * L
    vol = ProbeVolume(c, (0, 0, 0), (1, 1, 1))
    export(vol, "unity", tmp_path / "u.json")
    with open(tmp_path / "u.json") as f:
        s = np.array(json.load(f)["probes"][0]["sh"]).reshape(3, 9)
    np.testing.assert_allclose(s[:, 0], L, rtol=1e-6)
    np.testing.assert_allclose(s[:, 1:], 0.0, atol=1e-12)


@pytest.mark.parametrize("mirror", ["z", "x"])
def test_unity_relocated_probes_say_where_they_were_captured(mirror, rng, tmp_path):
    # Positions stay the grid's (what the probes are interpolated over); a probe the bake moved
    # also carries captured_at, its moved position in Unity's frame.
    base = positive_volume(rng, (3, 2, 4))
    r = np.zeros(base.grid.shape + (3,))
    r[1, 0, 2] = 0.3 * base.grid.spacing
    vol = ProbeVolume(base.coeffs, base.grid.bounds_min, base.grid.bounds_max, base.validity, relocation=r)
    export(vol, "unity", tmp_path / "p.json", mirror=mirror)
    with open(tmp_path / "p.json") as f:
        probes = json.load(f)["probes"]
    frame = UNITY_FRAMES[mirror]
    moved = [p for p in probes if "captured_at" in p]
    assert [p["index"] for p in moved] == [[2, 0, 1]]
    grid_point = vol.grid.positions()[1, 0, 2]
    np.testing.assert_allclose(moved[0]["position"], frame @ grid_point, atol=1e-12)
    np.testing.assert_allclose(moved[0]["captured_at"], frame @ (grid_point + r[1, 0, 2]), atol=1e-6)
