"""glTF exports (shgrid/export/gltf.py): the asset Babylon.js loads, read and evaluated as Babylon does.

Babylon.js is the reference loader of EXT_lights_image_based; what follows re-implements, in float64,
what it does with the asset (BabylonJS/Babylon.js, packages/dev; quoted in docs/exports.md):
- loaders/src/glTF/2.0/Extensions/EXT_lights_image_based.ts: ``SphericalHarmonics.FromArray(
  light.irradianceCoefficients)``, ``scaleInPlace(light.intensity)``,
  ``convertIrradianceToLambertianRadiance()`` (÷π), ``SphericalPolynomial.FromHarmonics``; the
  rotation becomes the texture's reflection matrix, inverted ``if (!...useRightHandedSystem)``; the
  images go to ``updateRGBDAsync`` with lodGenerationScale = (mips − 1) / log2(specularImageSize);
- core/src/Maths/sphericalPolynomial.ts: ``preScaledHarmonics`` = harmonics × ``SH3ylmBasisConstants``;
- core/src/Shaders/ShadersInclude/harmonicsFunctions.fx ``computeEnvironmentIrradiance`` and
  pbrBlockReflection.fx: the SH and the cube are looked up with ``reflectionMatrix * normal``, z
  negated under ``REFLECTIONMAP_OPPOSITEZ`` (set in right-handed scenes, materialHelper.functions.ts);
- loaders/src/glTF/2.0/glTFLoader.ts ``_createRootNode``: a left-handed scene's root node has
  rotation [0, 1, 0, 0] and scale [1, 1, -1];
- core/src/Misc/environmentTextureTools.ts ``UploadLevelsAsync``: faces uploaded with invertY
  (or through rgbdDecode, which keeps that orientation); helperFunctions.fx ``fromRGBD``;
  Materials/Textures/Filtering/hdrFiltering.ts: mip lod of a prefiltered chain is GGX
  α = 2^(lod / lodGenerationScale) / width, and 0 for lod 0; hdrFilteringFunctions.fx ``radiance``;
- the cube-map face selection of OpenGL (sc, tc, ma table), which WebGL samples with.
"""

import base64
import io
import json
import math
import os
import struct

import numpy as np
import pytest
from PIL import Image

from shgrid import cli
from shgrid.core import sh
from shgrid.core.errors import ShgridError, ShgridWarning
from shgrid.export import export, gltf
from shgrid.volume import ProbeVolume

from conftest import RTOL_EXPORT, assert_relative, positive_volume, random_unit

DIRECTIONS = 2000
HANDEDNESS = ("left", "right")
EXT = "EXT_lights_image_based"

# Babylon's SH3ylmBasisConstants and SH3ylmBasisTrigonometricTerms (sphericalPolynomial.ts).
BABYLON_YLM = np.array([
    math.sqrt(1 / (4 * math.pi)),
    -math.sqrt(3 / (4 * math.pi)), math.sqrt(3 / (4 * math.pi)), -math.sqrt(3 / (4 * math.pi)),
    math.sqrt(15 / (4 * math.pi)), -math.sqrt(15 / (4 * math.pi)), math.sqrt(5 / (16 * math.pi)),
    -math.sqrt(15 / (4 * math.pi)), math.sqrt(15 / (16 * math.pi)),
])
# SHCosKernelConvolution (sphericalPolynomial.ts), per coefficient.
BABYLON_COS_KERNEL = np.array([math.pi] + [2 * math.pi / 3] * 3 + [math.pi / 4] * 5)


def babylon_terms(d):
    """SH3ylmBasisTrigonometricTerms, the polynomials computeEnvironmentIrradiance multiplies in."""
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    return np.stack([np.ones_like(x), y, z, x, y * x, y * z, 3 * z * z - 1, z * x, x * x - y * y], axis=-1)


def rotate(q, v):
    """v rotated by the unit quaternion q = (x, y, z, w): what Matrix.FromQuaternionToRef's matrix does
    to a direction in the shader (the order never matters here: the exported rotation is a half-turn)."""
    u = np.asarray(q[:3], np.float64)
    w = float(q[3])
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def babylon_direction(light, v, handedness):
    """The direction Babylon looks the environment up with for a glTF-frame direction v (..., 3)."""
    q = np.array(light.get("rotation", [0.0, 0.0, 0.0, 1.0]), np.float64)
    if handedness == "left":
        world = rotate([0.0, 1.0, 0.0, 0.0], v * np.array([1.0, 1.0, -1.0]))  # glTF root node
        return rotate(q * np.array([-1.0, -1.0, -1.0, 1.0]), world)  # Quaternion.Inverse(rotation)
    d = rotate(q, v)
    return d * np.array([1.0, 1.0, -1.0])  # REFLECTIONMAP_OPPOSITEZ


def babylon_matrix(light, handedness):
    """babylon_direction as a matrix (it is linear): d = M v."""
    return np.stack([babylon_direction(light, e, handedness) for e in np.eye(3)], axis=-1)


def babylon_irradiance(light, normals, handedness):
    """E(n) as Babylon's PBR shader has it (its E/π, times π), SPHERICAL_HARMONICS path (the default)."""
    c = np.array(light["irradianceCoefficients"], np.float64)  # SphericalHarmonics.FromArray
    c = c * light["intensity"]                                 # scaleInPlace(light.intensity)
    c = c / math.pi                                            # convertIrradianceToLambertianRadiance
    pre = c * BABYLON_YLM[:, None]                             # preScaleForRendering
    d = babylon_direction(light, normals, handedness)
    return math.pi * np.einsum("...i,ic->...c", babylon_terms(d), pre)


# --- reading the asset ------------------------------------------------------------------------


def read_asset(path):
    """(doc, buffer 0 bytes) of a .glb, or of a .gltf/.json whose buffer is a data: URI."""
    raw = open(path, "rb").read()
    if str(path).endswith(".glb"):
        magic, version, total = struct.unpack_from("<4sII", raw, 0)
        assert (magic, version, total) == (b"glTF", 2, len(raw))
        n, kind = struct.unpack_from("<I4s", raw, 12)
        assert kind == b"JSON" and n % 4 == 0
        doc = json.loads(raw[20:20 + n])
        m, kind = struct.unpack_from("<I4s", raw, 20 + n)
        assert kind == b"BIN\0" and m % 4 == 0 and 28 + n + m == len(raw)
        assert "uri" not in doc["buffers"][0]
        return doc, raw[28 + n:28 + n + m]
    doc = json.loads(raw)
    head, data = doc["buffers"][0]["uri"].split(",", 1)
    assert head == "data:application/octet-stream;base64"
    return doc, base64.b64decode(data)


def image_rgba(doc, payload, index):
    """Image ``index`` decoded: (S, S, 4) uint8, rows from the top of the picture."""
    image = doc["images"][index]
    assert image["mimeType"] == "image/png"
    view = doc["bufferViews"][image["bufferView"]]
    assert view["buffer"] == 0 and view["byteOffset"] + view["byteLength"] <= doc["buffers"][0]["byteLength"]
    png = payload[view["byteOffset"]:view["byteOffset"] + view["byteLength"]]
    with Image.open(io.BytesIO(png)) as im:
        assert im.format == "PNG" and im.mode == "RGBA", "a 4-channel PNG is RGBD to the extension"
        return np.asarray(im)


def from_rgbd(rgba):
    """helperFunctions.fx fromRGBD: toLinearSpace (pow 2.2), then rgb / a."""
    v = rgba.astype(np.float64) / 255.0
    return v[..., :3] ** 2.2 / v[..., 3:]


def rgbd_step(value, alpha8):
    """The most an 8-bit RGBD texel with this alpha can be off: half a step of its gamma value."""
    d = alpha8.astype(np.float64)[..., None] / 255.0
    v = (value * d) ** (1 / 2.2)
    return ((v + 0.5 / 255.0) ** 2.2 - v**2.2) / d


def light_of(doc):
    return doc["extensions"][EXT]["lights"][doc["scenes"][doc["scene"]]["extensions"][EXT]["light"]]


def mip_faces(doc, payload):
    """Every mip level's six faces, decoded: list of (6, s, s, 4) uint8."""
    return [np.stack([image_rgba(doc, payload, i) for i in row]) for row in light_of(doc)["specularImages"]]


# --- OpenGL's cube-map lookup -----------------------------------------------------------------

# Per face (+X, −X, +Y, −Y, +Z, −Z): major axis, and sc, tc as (sign, axis) of the direction.
GL_FACES = [(0, (-1, 2), (-1, 1)), (0, (1, 2), (-1, 1)), (1, (1, 0), (1, 2)),
            (1, (1, 0), (-1, 2)), (2, (1, 0), (-1, 1)), (2, (-1, 0), (-1, 1))]


def gl_lookup(d, size):
    """face, column, memory row (t = 0 first) of the texel OpenGL samples for direction d, and the
    direction of that texel's centre."""
    major = np.argmax(np.abs(d), axis=-1)
    sign = np.take_along_axis(d, major[..., None], -1)[..., 0]
    face = 2 * major + (sign < 0)
    col = np.empty(face.shape, np.int64)
    row = np.empty(face.shape, np.int64)
    centre = np.empty(d.shape)
    for f, (axis, (ss, sa), (ts, ta)) in enumerate(GL_FACES):
        on = face == f
        ma = np.abs(d[on, axis])
        s = 0.5 * (ss * d[on, sa] / ma + 1.0)
        t = 0.5 * (ts * d[on, ta] / ma + 1.0)
        col[on] = np.clip(np.floor(s * size), 0, size - 1)
        row[on] = np.clip(np.floor(t * size), 0, size - 1)
        c = np.zeros((on.sum(), 3))
        c[:, axis] = 1.0 if f % 2 == 0 else -1.0
        c[:, sa] = ss * (2.0 * (col[on] + 0.5) / size - 1.0)
        c[:, ta] = ts * (2.0 * (row[on] + 0.5) / size - 1.0)
        centre[on] = c / np.linalg.norm(c, axis=-1, keepdims=True)
    return face, col, row, centre


def hammersley(n):
    i = np.arange(n, dtype=np.uint64)
    bits = i.copy()
    rev = np.zeros(n, np.float64)
    for k in range(32):
        rev += ((bits >> np.uint64(k)) & np.uint64(1)).astype(np.float64) * 2.0 ** (-k - 1)
    return i.astype(np.float64) / n, rev


def babylon_prefiltered(coeffs, r, alpha, samples):
    """hdrFilteringFunctions.fx radiance(): Σ n·l L(l) / Σ n·l over l = reflect(−n, h), h drawn by
    hemisphereImportanceSampleDggx(hammersley(i, N), α), n = v = r; applied to L = Σ L_lm Y_lm."""
    u1, u2 = hammersley(samples)
    phi = 2 * math.pi * u1
    cos2 = (1 - u2) / (1 + (alpha * alpha - 1) * u2)
    noh = np.sqrt(cos2)
    sin_t = np.sqrt(1 - cos2)
    nol = 2 * cos2 - 1
    lt = np.stack([2 * noh * sin_t * np.cos(phi), 2 * noh * sin_t * np.sin(phi), nol], -1)
    keep = nol > 0
    lt, w = lt[keep], nol[keep]
    out = []
    for n in r:
        tangent = np.array([0.0, 0.0, 1.0]) if abs(n[2]) < 0.999 else np.array([1.0, 0.0, 0.0])
        tangent = np.cross(tangent, n)
        tangent /= np.linalg.norm(tangent)
        tbn = np.stack([tangent, np.cross(n, tangent), n], axis=-1)
        radiance = sh.basis(lt @ tbn.T) @ coeffs
        out.append((w[:, None] * radiance).sum(0) / w.sum())
    return np.array(out)


# --- the tests --------------------------------------------------------------------------------


@pytest.mark.parametrize("handedness", HANDEDNESS)
def test_babylon_shades_shgrids_irradiance(handedness, rng, tmp_path):
    vol = positive_volume(rng, (3, 3, 3))
    n = random_unit(rng, DIRECTIONS)
    out = tmp_path / "ibl.gltf"
    export(vol, "gltf", out, probe=(1, 2, 0))
    doc, _ = read_asset(out)
    light = light_of(doc)
    assert light["extras"]["shgrid"]["probe"] == [1, 2, 0]
    assert_relative(babylon_irradiance(light, n, handedness), sh.irradiance_sum(vol.coeffs[0, 2, 1], n),
                    RTOL_EXPORT, f"Babylon {handedness}-handed, probe (1, 2, 0)")
    x = np.array([-0.2, 0.4, 2.9])
    export(vol, "gltf", out, position=x)
    light = light_of(read_asset(out)[0])
    assert light["extras"]["shgrid"]["position"] == x.tolist()
    expected = vol.irradiance(np.tile(x, (DIRECTIONS, 1)), n, normal_offset=0.0).astype(np.float64)
    assert_relative(babylon_irradiance(light, n, handedness), expected, RTOL_EXPORT,
                    f"Babylon {handedness}-handed, at a position")


def test_babylon_frames_agree():
    # The exported half-turn makes the left- and right-handed lookups one mirror, d = (z, -y, -x).
    light = {"rotation": list(gltf.ROTATION)}
    for handedness in HANDEDNESS:
        np.testing.assert_allclose(babylon_matrix(light, handedness), gltf.LOOKUP, atol=1e-15)
        np.testing.assert_allclose(gltf.babylon_lookup(handedness), gltf.LOOKUP, atol=1e-15)
    with pytest.raises(ShgridError, match="unknown Babylon handedness 'up': use left or right"):
        gltf.babylon_lookup("up")


def test_change_of_frame_moves_the_function(rng):
    a = np.linalg.qr(rng.standard_normal((3, 3)))[0]  # any orthogonal matrix, mirrors included
    c = rng.standard_normal(9)
    d = random_unit(rng, 500)
    np.testing.assert_allclose(sh.basis(d) @ (gltf.sh_change_of_frame(a) @ c), sh.basis(d @ a) @ c, atol=1e-13)
    with pytest.raises(ShgridError, match="orthogonal 3 x 3 matrix"):
        gltf.sh_change_of_frame(2 * np.eye(3))


def test_band_factors_closed_forms():
    np.testing.assert_array_equal(gltf.ggx_band_factors(0.0), [1.0, 1.0, 1.0])
    # At α = 1 D is constant: the kernel is n·l on the hemisphere, whose bands are Â_l/π.
    np.testing.assert_allclose(gltf.ggx_band_factors(1.0), [1.0, 2 / 3, 1 / 4], rtol=1e-13)
    with pytest.raises(ShgridError, match=r"GGX alpha must lie in \[0, 1\]"):
        gltf.ggx_band_factors(1.5)


# 65536 Hammersley samples of a smooth order-2 integrand: the error falls as 1/N, measured ≤ 3e-5 of
# L00's radiance (at α = 1); a wrong band factor is off by ~1e-2 of it.
ATOL_PREFILTER_QMC = 1e-4
PREFILTER_SAMPLES = 65536


@pytest.mark.parametrize("alpha", [1 / 16, 1 / 8, 1 / 4, 1 / 2, 1.0])
def test_band_factors_are_babylons_prefilter(alpha, rng):
    coeffs = rng.standard_normal((9, 3))
    coeffs[0] = 6.0
    r = random_unit(rng, 40)
    band = np.array([0, 1, 1, 1, 2, 2, 2, 2, 2])
    ours = sh.basis(r) @ (coeffs * gltf.ggx_band_factors(alpha)[band][:, None])
    theirs = babylon_prefiltered(coeffs, r, alpha, PREFILTER_SAMPLES)
    np.testing.assert_allclose(ours, theirs, atol=ATOL_PREFILTER_QMC * 6.0 * sh.C00)


@pytest.mark.parametrize("suffix", [".gltf", ".glb", ".json"])
def test_asset_is_complete(suffix, rng, tmp_path):
    vol = positive_volume(rng, (2, 2, 2))
    out = tmp_path / f"ibl{suffix}"
    export(vol, "gltf", out, probe=(1, 1, 0))
    doc, payload = read_asset(out)
    assert doc["asset"]["version"] == "2.0"
    assert EXT in doc["extensionsUsed"]
    assert len(payload) == doc["buffers"][0]["byteLength"]
    # glTF.EXT_lights_image_based.schema.json: {lights: [light, ...]} (minItems 1), nothing else.
    ext = doc["extensions"][EXT]
    assert set(ext) == {"lights"} and len(ext["lights"]) >= 1
    # scene.EXT_lights_image_based.schema.json: "light" (a glTF id) required.
    ref = doc["scenes"][doc["scene"]]["extensions"][EXT]
    assert isinstance(ref["light"], int) and 0 <= ref["light"] < len(ext["lights"])
    # light.schema.json: required irradianceCoefficients, specularImages, specularImageSize; no others
    # than these and name, rotation, intensity, extensions, extras.
    light = light_of(doc)
    assert {"irradianceCoefficients", "specularImages", "specularImageSize"} <= set(light)
    assert set(light) <= {"name", "rotation", "intensity", "irradianceCoefficients", "specularImages",
                          "specularImageSize", "extensions", "extras"}
    q = light["rotation"]
    assert len(q) == 4 and all(isinstance(v, float) and 0.0 <= v <= 1.0 for v in q)
    assert math.isclose(sum(v * v for v in q), 1.0, rel_tol=1e-15)
    assert isinstance(light["intensity"], float)  # Babylon scales by it unconditionally
    c = light["irradianceCoefficients"]
    assert len(c) == 9 and all(len(row) == 3 and all(math.isfinite(v) for v in row) for row in c)
    size = light["specularImageSize"]
    chain = light["specularImages"]
    assert size > 0 and size & (size - 1) == 0, "UploadLevelsAsync: 'Texture size must be a power of two'"
    assert len(chain) == int(math.log2(size)) + 1, "a full chain: Babylon fills missing mips with black"
    used = set()
    for level, row in enumerate(chain):
        assert len(row) == 6 and all(isinstance(i, int) and 0 <= i < len(doc["images"]) for i in row)
        for i in row:
            assert image_rgba(doc, payload, i).shape == (size >> level, size >> level, 4)
        used.update(row)
    assert size >> (len(chain) - 1) == 1
    assert used == set(range(len(doc["images"]))) and len(used) == 6 * len(chain)
    assert {v["buffer"] for v in doc["bufferViews"]} == {0}


@pytest.mark.parametrize("handedness", HANDEDNESS)
def test_specular_images_hold_the_probes_radiance(handedness, rng, tmp_path):
    vol = positive_volume(rng, (2, 2, 2))
    coeffs = vol.coeffs[1, 0, 1]
    out = tmp_path / "ibl.glb"
    export(vol, "gltf", out, probe=(1, 0, 1))
    doc, payload = read_asset(out)
    light = light_of(doc)
    size = light["specularImageSize"]
    levels = mip_faces(doc, payload)
    scale = (len(levels) - 1) / math.log2(size)  # the loader's lodGenerationScale
    m = babylon_matrix(light, handedness)
    omega = random_unit(rng, 3000)
    band = np.array([0, 1, 1, 1, 2, 2, 2, 2, 2])
    for lod, faces in enumerate(levels):
        s = size >> lod
        face, col, row, centre = gl_lookup(omega @ m.T, s)
        rgba = faces[face, s - 1 - row, col]  # uploaded with invertY: memory row 0 is the image's last
        alpha = 0.0 if lod == 0 else 2.0 ** (lod / scale) / size
        filtered = coeffs * gltf.ggx_band_factors(alpha)[band][:, None]
        expected = np.maximum(sh.basis(centre @ m) @ filtered, 0.0)  # the centre in glTF's frame: Mᵀ d
        got = from_rgbd(rgba)
        bound = rgbd_step(expected, rgba[..., 3]) + 1e-12
        worst = np.argmax(np.abs(got - expected) / bound)
        assert (np.abs(got - expected) <= bound).all(), \
            f"mip {lod}, face {face.flat[worst // 3]}: {got.flat[worst]} vs {expected.flat[worst]}"


# Babylon's own cube → SH projection of the 32² mip 0 (texel-centre quadrature, 8-bit RGBD texels)
# against the exact coefficients: measured ≤ 1e-4 of the L00 coefficient; the same cube read without
# Babylon's vertical flip is off by ≥ 1e-2 of it (a wrong face or frame by as much).
RTOL_CUBE_PROJECTION = 1e-3


def test_babylons_projection_of_the_cube_gives_the_coefficients(rng, tmp_path):
    """CubeMapToSphericalPolynomialTools.ConvertCubeMapToSphericalPolynomial (cubemapToSphericalPolynomial.ts)
    on mip 0: the SH and the cube describe one environment in the frame Babylon samples both with."""
    c = np.zeros((1, 1, 1, 9, 3))
    c[..., 0, :] = [6.0, 6.5, 7.0]
    c[..., 1:, :] = 0.25 * rng.standard_normal((8, 3))
    vol = ProbeVolume(c, (0, 0, 0), (1, 1, 1))
    assert (sh.basis(random_unit(rng, 20000)) @ c[0, 0, 0] > 0).all(), "needs radiance > 0: no clamping"
    out = tmp_path / "ibl.gltf"
    export(vol, "gltf", out, probe=(0, 0, 0))
    doc, payload = read_asset(out)
    light = light_of(doc)
    faces = from_rgbd(mip_faces(doc, payload)[0])[:, ::-1]  # the texture's memory rows (invertY)
    size = faces.shape[1]
    # FileFaces: normal, file x axis, file y axis, per face (+X, −X, +Y, −Y, +Z, −Z).
    file_faces = [((1, 0, 0), (0, 0, -1), (0, -1, 0)), ((-1, 0, 0), (0, 0, 1), (0, -1, 0)),
                  ((0, 1, 0), (1, 0, 0), (0, 0, 1)), ((0, -1, 0), (1, 0, 0), (0, 0, -1)),
                  ((0, 0, 1), (1, 0, 0), (0, -1, 0)), ((0, 0, -1), (-1, 0, 0), (0, -1, 0))]
    du = 2.0 / size
    uv = du * (np.arange(size) + 0.5) - 1.0

    def area(x, y):
        return np.arctan2(x * y, np.sqrt(x * x + y * y + 1))

    harmonics = np.zeros((9, 3))
    total = 0.0
    v, u = np.meshgrid(uv, uv, indexing="ij")  # row y, column x
    h = 0.5 * du
    solid = area(u - h, v - h) - area(u - h, v + h) - area(u + h, v - h) + area(u + h, v + h)
    for f, (normal, fx, fy) in enumerate(file_faces):
        d = np.array(fx) * u[..., None] + np.array(fy) * v[..., None] + np.array(normal)
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
        harmonics += np.einsum("yxi,yx,yxc->ic", babylon_terms(d) * BABYLON_YLM, solid, faces[f])  # addLight
        total += solid.sum()
    harmonics *= 4 * math.pi / total                  # correctionFactor
    harmonics *= BABYLON_COS_KERNEL[:, None]          # convertIncidentRadianceToIrradiance
    ours = np.array(light["irradianceCoefficients"])
    np.testing.assert_allclose(harmonics, ours, atol=RTOL_CUBE_PROJECTION * abs(ours[0]).max())


def test_cli_gltf(rng, tmp_path, capsys):
    vol_path = tmp_path / "vol.npz"
    positive_volume(rng, (3, 2, 2)).save(vol_path)
    glb = tmp_path / "probe.glb"
    assert cli.main(["export", str(vol_path), "--to", "gltf", "-o", str(glb), "--probe", "2", "1", "0"]) == 0
    assert capsys.readouterr().out.startswith(f"{glb}: glTF asset")
    assert light_of(read_asset(glb)[0])["extras"]["shgrid"]["probe"] == [2, 1, 0]
    before = glb.read_bytes()
    # Existing outputs are kept unless --force, as for every export.
    argv = ["export", str(vol_path), "--to", "gltf", "-o", str(glb), "--position", "0", "1", "2.5"]
    assert cli.main(argv) == 2
    assert "already exists; pass --force to replace it" in capsys.readouterr().err
    assert glb.read_bytes() == before
    assert cli.main(argv + ["--force"]) == 0
    assert light_of(read_asset(glb)[0])["extras"]["shgrid"]["position"] == [0.0, 1.0, 2.5]
    assert sorted(os.listdir(tmp_path)) == ["probe.glb", "vol.npz"]  # no temporaries left
    assert cli.main(["export", str(vol_path), "--to", "gltf", "-o", str(tmp_path / "p.png"), "--probe", "0", "0", "0"]) == 2
    assert "unknown output type '.png'; use one of .gltf, .glb, .json" in capsys.readouterr().err


def test_failed_write_keeps_the_old_file(rng, tmp_path, monkeypatch):
    vol = positive_volume(rng, (2, 2, 2))
    out = tmp_path / "ibl.gltf"
    export(vol, "gltf", out, probe=(0, 0, 0))
    before = out.read_bytes()

    class FullDisk(io.FileIO):
        def write(self, data):
            super().write(data[: len(data) // 2])
            raise OSError(28, "No space left on device")

    monkeypatch.setattr(gltf, "open", lambda path, mode: FullDisk(path, "wb"), raising=False)
    with pytest.raises(ShgridError, match=r"ibl\.gltf: no space left on the device: it needs more than the [\d,]+ "
                                          r"bytes .* written when the write failed and [\d,]+ bytes .* are free"):
        export(vol, "gltf", out, probe=(1, 1, 1))
    assert out.read_bytes() == before and os.listdir(tmp_path) == ["ibl.gltf"]


def test_radiance_beyond_rgbd_warns(tmp_path):
    c = np.zeros((1, 1, 1, 9, 3))
    c[..., 0, :] = 2000.0  # radiance 564: more than RGBD's 255
    vol = ProbeVolume(c, (0, 0, 0), (1, 1, 1))
    out = tmp_path / "hot.gltf"
    with pytest.warns(ShgridWarning, match=r"hot.gltf: the probe's radiance reaches 564\.19, above the 255 RGBD"):
        export(vol, "gltf", out, probe=(0, 0, 0))
    # The irradiance stays exact: E = π · 564.19 for every normal.
    n = random_unit(np.random.default_rng(0), 100)
    e = babylon_irradiance(light_of(read_asset(out)[0]), n, "left")
    np.testing.assert_allclose(e, np.pi * 2000.0 * sh.C00, rtol=1e-12)
