"""The baker's capture (kernels/capture.cl + direct.h + probe_rays.h + rng.h) vs its float64 mirror
(shgrid.reference.capture) on tiny scenes with the same seeds: every ray's hit record, the texel
maps, the SH coefficients, the back-face fractions and validity, the distance maps, and the delta
lights the bake adds at the probes. The closed-form checks of the whole bake are in test_bake.py."""

import math

import numpy as np
import pytest

from shgrid.bake import BakeSettings, bake
from shgrid.bake.capture import capture_brick  # the kernel path
from shgrid.bake.context import VISIBILITY_REACH, bake_context
from shgrid.core import cubemap, sh
from shgrid.io import exr
from shgrid.reference import capture as ref
from shgrid.scene import load_scene

from conftest import LAMP_CORNER, RTOL_PROJECT, SLAB, SQUARE_LAMP

# t of a primary ray, float32 kernel vs float64: as in test_trace (measured ≤ 6e-7 here).
RTOL_T = 1e-5
# A texel map value: ~100 float32 operations of 6e-8 each (shadow-ray geometry, MIS weights, the
# sum over K² rays × (lights + 2 light samples)) on terms of one sign; measured ≤ 4e-7 here.
RTOL_TEXEL = 1e-5
# ... plus this fraction of the map's largest texel, for texels near zero (grazing geometry makes
# the relative error of a tiny term large without mattering).
ATOL_TEXEL_FRACTION = 1e-6
# Rays (primary, shadow, emitter or sky samples, probe-visibility segments) that pass within float32
# rounding (~1e-7 of the scene) of a triangle's edge can go either way in the two tracers; with
# ~1e5 such rays per scene about 0.1 are expected, and none were seen. So at most this many ray codes,
# masks or texels may disagree per scene: a real error shows on hundreds.
MAX_EDGE_CASES = 2

# A room: a floor, a wall between the probe columns, a closed crate around probe 0 (which sees only
# back faces where it stands: relocation moves it out), a ceiling lamp and a small red emitter of different power (the emitter CDF),
# a point, a spot and a directional light, and a constant sky through the open sides.
ROOM = """
[[material]]
name = "grey"
albedo = [0.6, 0.5, 0.4]
[[material]]
name = "lamp"
albedo = [0.3, 0.3, 0.3]
emission = [4, 3.5, 3]
[[material]]
name = "red_lamp"
albedo = [0.2, 0.2, 0.2]
emission = [2, 0.2, 0.1]
[[object]]
shape = "quad"
corner = [-2.1, 0, 2.3]
edge1 = [4.4, 0, 0]
edge2 = [0, 0, -4.5]
material = "grey"
[[object]]
shape = "box"
min = [0.31, 0.0, -1.13]
max = [0.52, 1.27, 0.94]
material = "grey"
[[object]]
shape = "box"
min = [-1.17, 0.29, -0.93]
max = [-0.91, 0.48, -0.72]
material = "grey"
[[object]]
shape = "quad"
corner = [-0.83, 1.61, 0.67]
edge1 = [0, 0, -1.21]
edge2 = [0.97, 0, 0]
material = "lamp"
[[object]]
shape = "quad"
corner = [1.7, 0.2, 0.2]
edge1 = [0, 0, -0.6]
edge2 = [0, 0.5, 0]
material = "red_lamp"
[[light]]
type = "point"
position = [-1.13, 1.07, 0.41]
intensity = [3, 2, 1]
[[light]]
type = "spot"
position = [1.02, 1.43, 0.07]
direction = [0.1, -1, 0.05]
intensity = [5, 5, 5]
inner_deg = 20
outer_deg = 50
[[light]]
type = "directional"
direction = [0.3, -1, 0.2]
irradiance = [0.5, 0.4, 0.3]
[sky]
radiance = [0.2, 0.3, 0.4]
[grid]
min = [-1.03, 0.37, -0.81]
max = [1.07, 1.02, 0.79]
dims = [2, 2, 2]
"""

# A yard under an environment map (a lat-long EXR written by the test): a floor and a block, a
# directional and a point light, no emitters (the sky is then sampled by shadow rays alone), one
# probe along y (an axis of one probe).
YARD = """
[[material]]
name = "stone"
albedo = [0.5, 0.55, 0.45]
[[object]]
shape = "quad"
corner = [-3.1, 0, 2.9]
edge1 = [6.3, 0, 0]
edge2 = [0, 0, -6.1]
material = "stone"
[[object]]
shape = "box"
min = [-0.231, 0.0, -0.373]
max = [0.417, 0.861, 0.293]
material = "stone"
[[light]]
type = "directional"
direction = [-0.4, -1, 0.3]
irradiance = [0.8, 0.7, 0.6]
[[light]]
type = "point"
position = [1.3, 0.6, -0.9]
intensity = [1, 2, 3]
[sky]
envmap = "sky.exr"
intensity = 0.7
[grid]
min = [-1.213, 0.547, -0.771]
max = [1.193, 0.547, 0.834]
dims = [3, 1, 2]
"""

# (scene, settings, probes per brick): K = 2 with jitter in the room, K = 1 in the yard.
CASES = {
    "room": (ROOM, dict(face_size=6, texel_samples=2, light_samples=4, seed=11, visibility_size=4), 3),
    "yard": (YARD, dict(face_size=4, texel_samples=1, light_samples=4, seed=5, visibility_size=4), 4),
}


def load(tmp_path, text):
    if "envmap" in text:
        rng = np.random.default_rng(3)
        exr.write_latlong(str(tmp_path / "sky.exr"), rng.uniform(0.1, 2.0, (8, 16, 3)).astype(np.float32))
    path = tmp_path / "scene.toml"
    path.write_text("# right-handed, y-up, metres\n" + text)
    return load_scene(path)


@pytest.fixture(scope="module", params=sorted(CASES))
def case(request, tmp_path_factory):
    """A scene, its settings, and the kernel's and the mirror's captures of every probe."""
    text, kw, brick = CASES[request.param]
    tmp = tmp_path_factory.mktemp(request.param)
    scene = load(tmp, text)
    s = BakeSettings.from_scene(scene, bounces=1, **kw)
    n = scene.grid.count
    # Bricks of uneven size: the counters use the global probe index, whatever the brick.
    caps = [capture_brick(scene, s, b0, min(b0 + brick, n), True, wanted=frozenset(range(n)))  # with texel maps
            for b0 in range(0, n, brick)]
    kernel = {k: np.concatenate([c[k] for c in caps])
              for k in ("total", "indirect", "second", "backface", "visibility", "rays")}
    kernel["maps"] = np.stack([c["maps"][p] for c in caps for p in sorted(c["maps"])])
    kernel["maps_second"] = np.stack([c["maps_second"][p] for c in caps for p in sorted(c["maps_second"])])
    # Probes moved by relocation (the bake's pre-pass) capture, and are looked at, where they stand.
    mirror = ref.capture(scene, np.arange(n), s.face_size, s.texel_samples, s.light_samples, s.seed, True,
                         s.visibility_size, VISIBILITY_REACH, relocation=bake_context(scene, s).offsets)
    return request.param, scene, s, kernel, mirror


def test_ray_records(case):
    name, scene, s, kernel, mirror = case
    n = scene.grid.count
    rays = kernel["rays"]
    code, t, mask = (rays[c].reshape(n, -1) for c in ("code", "t", "mask"))
    same = code == mirror["code"]
    assert (~same).sum() <= MAX_EDGE_CASES, f"{name}: {(~same).sum()} rays hit another triangle"
    hit = same & (code != -1)
    np.testing.assert_allclose(t[hit], mirror["t"][hit], rtol=RTOL_T, atol=0, err_msg=name)
    assert np.isinf(t[same & (code == -1)]).all()
    # The final-gather rays: their hits, the masks of the probes that see them, their records.
    gcode, gather = rays["gcode"].reshape(n, -1), rays["gather"].reshape(n, -1, 9)
    gsame = same & (gcode == mirror["gcode"])
    assert (same & ~gsame).sum() <= MAX_EDGE_CASES, f"{name}: {(same & ~gsame).sum()} gather rays hit another triangle"
    assert (mask[gsame] != mirror["mask"][gsame]).sum() <= MAX_EDGE_CASES, f"{name}: probe-visibility masks"
    lit = gsame & (gcode >= 0)
    # y and its normal within float32 rounding of the scene's size, the throughput of its own size.
    want = mirror["gather"][lit]
    scale = np.concatenate([np.full(6, np.abs(want[:, :3]).max()), np.abs(want[:, 6:]).max(axis=0)])
    err = np.abs(gather[lit] - want) / (RTOL_TEXEL * np.maximum(np.abs(want), scale))
    assert err.max() <= 1, f"{name}: gather records {err.max():.3g}x the tolerance"
    assert (gather[~(gcode >= 0)] == 0).all() and (mask[~(gcode >= 0)] == 0).all()
    # Misses and front hits occur (back faces: the room's crate, test_backface_fraction_and_validity),
    # gather rays that hit and miss, and cells whose probes see a gather hit in more than one way.
    assert (code == -1).any() and (code >= 0).any(), name
    assert (gcode[code >= 0] >= 0).any() and (gcode[code >= 0] == -1).any(), name
    assert len(np.unique(mask[gcode >= 0])) > 2, f"{name}: the probe-visibility masks are not exercised"


def odd_texels(kernel_maps, mirror_maps, name):
    """Texels outside the float32 tolerance (at most MAX_EDGE_CASES), and what they may move each
    probe's coefficients by: Σ over them of |difference| × solid angle × max |Y_lm|, (P,)."""
    scale = np.abs(mirror_maps).max()
    err = np.abs(kernel_maps - mirror_maps).max(axis=-1)
    tol = RTOL_TEXEL * np.abs(mirror_maps).max(axis=-1) + ATOL_TEXEL_FRACTION * scale
    odd = err > tol
    assert odd.sum() <= MAX_EDGE_CASES, f"{name}: {odd.sum()} texels differ, worst {(err / tol).max():.3g}x tolerance"
    size = int(round(math.sqrt(kernel_maps.shape[1] / 6)))
    omega = cubemap.texel_solid_angles(size).reshape(-1)
    ymax = np.abs(sh.basis(cubemap.texel_directions(size))).max()
    return odd, (np.where(odd, err, 0.0) * omega).sum(axis=1) * ymax


def assert_coefficients(kernel, mirror, slack, what):
    """Kernel vs mirror SH (P, 9, 3) within the projection's float32 tolerance of the largest
    coefficient, plus the per-probe slack of odd texels."""
    tol = RTOL_PROJECT * np.abs(mirror).max() + slack[:, None, None]
    ratio = np.abs(kernel - mirror) / tol
    assert (ratio <= 1).all(), f"{what}: {ratio.max():.3g}x the tolerance at probe {np.argmax(ratio.max(axis=(1, 2)))}"


def test_texel_maps_and_coefficients(case):
    name, scene, s, kernel, mirror = case
    odd, slack = odd_texels(kernel["maps"], mirror["maps_total"], name)
    assert_coefficients(kernel["total"], mirror["total"], slack, f"{name} total")
    # The indirect layer has no texel maps to compare; where the ray codes agree its texels differ
    # by exactly what the total's do (emission and sky are the same), so the same slack holds.
    assert_coefficients(kernel["indirect"], mirror["indirect"], slack, f"{name} indirect")
    assert np.abs(mirror["indirect"]).max() > 0.01 * np.abs(mirror["total"]).max(), f"{name}: no direct light"
    # The second reflection, through the final-gather rays.
    _, slack2 = odd_texels(kernel["maps_second"], mirror["maps_second"], f"{name} second")
    assert_coefficients(kernel["second"], mirror["second"], slack2, f"{name} second")
    assert np.abs(mirror["second"]).max() > 0.05 * np.abs(mirror["indirect"]).max(), f"{name}: no second reflection"


def test_backface_fraction_and_validity(case):
    name, scene, s, kernel, mirror = case
    rays_per_probe = 6 * s.face_size**2 * s.texel_samples**2
    np.testing.assert_allclose(kernel["backface"], mirror["backface"], rtol=0,
                               atol=MAX_EDGE_CASES / rays_per_probe, err_msg=name)
    assert np.array_equal(kernel["backface"] <= s.backface_threshold, mirror["backface"] <= s.backface_threshold)
    if name == "room":  # probe 0 stands in a closed crate: relocation moves it out, and it is valid
        # (tests/test_bake_relocate.py: without relocation every ray meets the crate's inside)
        assert (bake_context(scene, s).offsets[0] != 0).any()
        assert (mirror["backface"] < s.backface_threshold).all()


def test_visibility_maps(case):
    # Each ray's distance is t × |its own direction|: with K > 1 (the room) a jittered ray's, not its
    # texel centre's (up to 3 % apart at S = 6).
    name, scene, s, kernel, mirror = case
    np.testing.assert_allclose(kernel["visibility"], mirror["visibility"], rtol=RTOL_T, atol=0, err_msg=name)


@pytest.mark.parametrize("bounces", [0, 1])
def test_bake_adds_the_delta_lights(tmp_path, bounces):
    # The whole capture through bake: what the probes see (emitters and sky only with no bounce,
    # direct light at the hits with one), plus the point, spot and directional lights at the probes;
    # the indirect layer (none with no bounce) and validity.
    scene = load(tmp_path, ROOM)
    s = BakeSettings.from_scene(scene, bounces=bounces, **CASES["room"][1])
    vol, _ = bake(scene, s)
    m = ref.capture(scene, np.arange(scene.grid.count), s.face_size, s.texel_samples, s.light_samples, s.seed,
                    bounces > 0, s.visibility_size, VISIBILITY_REACH, relocation=vol.relocation)
    deltas = ref.delta_lights(scene, vol.probe_positions())
    expected = m["total"] + deltas
    scale = np.abs(expected).max()
    np.testing.assert_allclose(vol.coeffs.reshape(-1, 9, 3), expected, rtol=0, atol=RTOL_PROJECT * scale)
    np.testing.assert_allclose(vol.indirect.reshape(-1, 9, 3), m["indirect"], rtol=0,
                               atol=RTOL_PROJECT * np.abs(m["indirect"]).max())
    assert (np.abs(m["indirect"]).max() > 0) == (bounces > 0)
    assert vol.validity.reshape(-1).tolist() == (m["backface"] <= s.backface_threshold).astype(float).tolist()
    # The lights reach the other probes; the crate hides probe 0's grid point from all of them, and
    # relocation moved the probe out to where they reach it too.
    hidden = ref.delta_lights(scene, scene.grid.positions().reshape(-1, 3)[:1])
    assert np.abs(deltas[1:]).max() > 0.1 * scale and np.abs(hidden).max() == 0 and np.abs(deltas[0]).max() > 0


ORIGIN_PROBE = """
[grid]
min = [0, 0, 0]
max = [0, 0, 0]
dims = [1, 1, 1]
"""


def square_lamp_exact() -> float:
    """E at the origin facing up under SQUARE_LAMP: Le Σ over the four corner rectangles of
    X/√(1+X²) atan(Y/√(1+X²)) + Y/√(1+Y²) atan(X/√(1+Y²)), X, Y = sides / height, halved."""
    h = 0.9

    def corner(a, b):
        x, y = a / h, b / h
        sx, sy = math.hypot(1, x), math.hypot(1, y)
        return 0.5 * (x / sx * math.atan(y / sx) + y / sy * math.atan(x / sy))

    return 2.0 * sum(corner(a, b) for a in (0.4, 0.7) for b in (0.6, 0.5))


def lamp_estimates(scene, normals, light_samples, whole=False, seed=1):
    """Direct-light estimates at the origin (one per normal, each on its own counters)."""
    n = len(normals)
    return ref.direct_irradiance(ref.scene_arrays(scene), np.zeros((n, 3)), normals, seed, np.zeros(n, int),
                                 np.arange(n), light_samples, whole=whole)


def test_mirror_direct_light_under_a_square_lamp(tmp_path):
    # The mirror's emitter/cosine MIS against the closed form.
    scene = load(tmp_path, SQUARE_LAMP + ORIGIN_PROBE)
    e = lamp_estimates(scene, np.tile([0.0, 1.0, 0.0], (1024, 1)), 64)
    # One estimate spreads by 0.6 % (stratified samples), so their mean by 0.02 %: 0.4 % still
    # catches a missing MIS weight (2x) or a pdf left per m² instead of per steradian.
    np.testing.assert_allclose(e.mean(axis=0), square_lamp_exact(), rtol=4e-3)


def test_radical_inverses_and_rotation():
    # rng_radinv2_24 / rng_radinv3_24's mirror against the digits written out, and a rotated point
    # s = 0 is the plain counter-based uniform (what keeps one-sample bakes' numbers).
    s = np.arange(3000)
    for base in (2, 3):
        expect = []
        for v in s:
            num, den, k = 0, 1, int(v)
            while k:
                num, den, k = num * base + k % base, den * base, k // base
            expect.append((num << 24) // den)
        np.testing.assert_array_equal(ref.radical_inverse24(s, base), expect)
    assert len(set(ref.radical_inverse24(np.arange(64), 3).tolist())) == 64
    u = ref.rng_uniform(7, np.arange(50), 3, 0, ref.DIM_SKY + 1)
    np.testing.assert_array_equal(ref.rng_rotated(7, np.arange(50), 3, ref.DIM_SKY + 1, 0), u)
    shifted = ref.rng_rotated(7, np.arange(50), 3, ref.DIM_SKY + 1, ref.radical_inverse24(1, 2))
    np.testing.assert_array_equal(shifted, (u + 0.5) % 1.0)


def test_light_samples_are_stratified(tmp_path):
    # 64 samples of one point spread far less than 64 independent ones would: one sample per
    # estimate is plain independent sampling (its spread / 8 is what 64 independent samples give).
    scene = load(tmp_path, SQUARE_LAMP + ORIGIN_PROBE)
    tilted = np.tile([0.3, 1.0, -0.2], (4096, 1)) / np.linalg.norm([0.3, 1.0, -0.2])
    one = lamp_estimates(scene, tilted, 1)[:, 0]
    many = lamp_estimates(scene, tilted[:256], 64)[:, 0]
    np.testing.assert_allclose(many.mean(), one.mean(), rtol=4 * one.std() / one.mean() / 64)
    assert many.std() < 0.35 * one.std() / 8, (many.std(), one.std() / 8)   # measured 0.22


def test_whole_emitters_in_full_view_are_exact(tmp_path):
    # Nothing hides the lamp: the closed form alone, whatever the seed, facing up and tilted so
    # that the lamp straddles the horizon (clipped there); the tilted value against MIS's mean.
    scene = load(tmp_path, SQUARE_LAMP + ORIGIN_PROBE)
    assert ref.scene_arrays(scene).whole
    up = np.tile([0.0, 1.0, 0.0], (8, 1))
    # The scene holds its vertices in float32 (0.9 is off by 3e-8 of itself there).
    np.testing.assert_allclose(lamp_estimates(scene, up, 4, whole=True), square_lamp_exact(), rtol=1e-6)
    tilt = np.array([[np.sin(1.2), np.cos(1.2), 0.0]])            # 69° toward +x: the lamp's -x part is below
    exact = lamp_estimates(scene, tilt, 4, whole=True)[0, 0]
    mis = lamp_estimates(scene, np.repeat(tilt, 2048, axis=0), 64)[:, 0]
    np.testing.assert_allclose(exact, mis.mean(), rtol=5 * mis.std() / math.sqrt(len(mis)) / mis.mean())
    assert 0 < exact < 0.9 * lamp_estimates(scene, np.array([[0.0, 1.0, 0.0]]), 4, whole=True)[0, 0]
    behind = lamp_estimates(scene, np.array([[0.0, -1.0, 0.0]]), 4, whole=True)
    np.testing.assert_array_equal(behind, 0.0)


def test_whole_emitters_are_unbiased_in_a_penumbra(tmp_path):
    # The slab hides part of the lamp: closed form less the hidden light's area samples, against
    # MIS, both averaged over independent counters. (Here, where 40 % of the lamp is hidden, the
    # two spread alike; the closed form's gain is where the emitters are in full view.)
    scene = load(tmp_path, SQUARE_LAMP + SLAB + ORIGIN_PROBE)
    up = np.tile([0.0, 1.0, 0.0], (1024, 1))
    whole, mis = lamp_estimates(scene, up, 16, whole=True)[:, 0], lamp_estimates(scene, up, 16)[:, 0]
    se = math.hypot(whole.std(), mis.std()) / math.sqrt(len(up))
    assert abs(whole.mean() - mis.mean()) < 4 * se, (whole.mean(), mis.mean(), se)
    assert 0.2 * square_lamp_exact() < whole.mean() < 0.9 * square_lamp_exact()


# A corner under a lamp and a sky: a floor, a wall, a lamp facing down (its back is a back face),
# one probe. What the capture's estimator (emitters and sky by MIS, then the final-gather ray to y
# with the direct light sampled again there) must average to: the brute-force path tracer below.
CORNER = LAMP_CORNER + """
[grid]
min = [0.2, 0.45, 0.05]
max = [0.2, 0.45, 0.05]
dims = [1, 1, 1]
"""


def path_traced_reflections(scene, face_size, paths, rng):
    """Brute force: from each texel centre of the probe, ``paths`` paths of cosine-sampled
    reflections with no light sampling (a path scores where it meets an emitter's front or escapes
    to the sky). Returns the SH (2, B, 9, 3) of the first and the second reflection in B = 16
    independent batches of the paths."""
    a = ref.scene_arrays(scene)
    s = face_size
    d = ref.probe_rays(s, 1, 0, [0]).reshape(-1, 3)
    d = np.repeat(d / np.linalg.norm(d, axis=1, keepdims=True), paths, axis=0)
    o = np.repeat(scene.grid.positions().reshape(-1, 3), len(d), axis=0)
    scores = np.zeros((2, len(d), 3))
    weight = np.ones((len(d), 3))
    alive = np.ones(len(d), bool)
    for bounce in range(3):
        h = ref_trace_closest(a, o, d)
        front = alive & (h.triangle >= 0) & h.front
        tri = np.maximum(h.triangle, 0)
        if bounce > 0:   # the light that reaches the previous hit: an emitter's front, or the sky
            scores[bounce - 1] += np.where((front & (a.pdf_a[tri] > 0))[:, None], weight * a.emission[tri], 0.0)
            scores[bounce - 1] += np.where((alive & (h.triangle < 0))[:, None], weight * ref.sky_radiance(a, d), 0.0)
        alive = front
        if bounce == 2:
            break
        x = o + np.where(alive, h.t, 0.0)[:, None] * d
        n = a.normal[tri]
        weight = weight * a.albedo[tri]            # cosine sampling: ρ/π · cos / (cos/π) = ρ
        tu, tv = ref.onb(n)
        u1, u2 = rng.random(len(d)), rng.random(len(d))
        r, phi = np.sqrt(u1), 2 * math.pi * u2
        d = (r * np.cos(phi))[:, None] * tu + (r * np.sin(phi))[:, None] * tv + np.sqrt(1 - u1)[:, None] * n
        o = x + a.epsilon * n
    maps = scores.reshape(2, 6 * s * s, 16, paths // 16, 3).mean(axis=3)          # (2, texels, B, 3)
    return ref_project(np.moveaxis(maps, 2, 1).reshape(-1, 6, s, s, 3)).reshape(2, 16, 9, 3)


def ref_trace_closest(a, o, d):
    from shgrid.reference.tracer import closest

    return closest(a.triangles, o, d, np.inf, epsilon=0.0)


def ref_project(maps):
    from shgrid.reference.project import project

    return project(maps)


@pytest.mark.parametrize("seeds, paths, max_se", [
    (48, 512, (0.012, 0.035)),
    pytest.param(384, 2048, (0.004, 0.012), marks=pytest.mark.slow),   # 8x the samples: 3x closer
])
def test_capture_estimator_is_unbiased(tmp_path, seeds, paths, max_se):
    # The mirror's first and second reflections (the capture's indirect and second), averaged over
    # seeds, against brute-force path tracing: within 4.5 standard errors of the difference. Those
    # are at most max_se of L00 (first, second reflection), so that a bias of 5 % (first) or 15 %
    # (second) shows, and a third of that with 8x the samples (slow): a missing MIS weight on the
    # gather ray's emitter hits, the second reflection's direct light counted twice or a gather ray
    # that is not cosine-distributed would be 50 % or more.
    scene = load(tmp_path, CORNER)
    face = 8
    runs = [ref.capture(scene, [0], face, 1, 1, seed, True) for seed in range(seeds)]
    est = np.stack([np.stack([r["indirect"][0], r["second"][0]]) for r in runs])    # (seeds, 2, 9, 3)
    bf = path_traced_reflections(scene, face, paths, np.random.default_rng(5))       # (2, 16, 9, 3)
    m_est, se_est = est.mean(axis=0), est.std(axis=0, ddof=1) / math.sqrt(seeds)
    m_bf, se_bf = bf.mean(axis=1), bf.std(axis=1, ddof=1) / math.sqrt(bf.shape[1])
    se = np.hypot(se_est, se_bf)
    for k, what in enumerate(("first reflection", "second reflection")):
        l00 = np.abs(m_bf[k, 0]).min()
        assert (se[k, 0] < max_se[k] * np.abs(m_bf[k, 0])).all(), \
            f"{what}: the standard error ({se[k, 0] / np.abs(m_bf[k, 0])} of L00) is too large to see a bias"
        z = np.abs(m_est[k] - m_bf[k]) / np.maximum(se[k], 1e-6 * l00)
        assert z.max() < 4.5, f"{what}: {z.max():.2f} standard errors apart at {np.unravel_index(z.argmax(), z.shape)}"
    assert (m_bf[1, 0] > 0.02 * m_bf[0, 0]).all(), "the second reflection is more than rounding"
