"""The baker's capture and bounce with per-hit materials (kernels/capture.cl, direct.h, material.h,
bounce.cl with MATERIALS=1) vs their float64 mirrors (shgrid.reference.capture, .bounce) on tiny
scenes built in Python: textured albedo (bilinear with KHR_texture_transform, NEAREST with mirror and
clamp wraps on a second UV set), vertex colours, a MASK canopy, a BLEND glass pane and a BLEND lamp,
a double-sided thin wall with probes behind it, and a double-sided, alpha-cut, textured emitter,
under a point light, an emissive quad and a sky. Same seeds, same counters, brute-force hits."""

import math

import numpy as np
import pytest

from shgrid.bake.bounce import bounce_brick
from shgrid.bake.capture import capture_brick, delta_lights_at_probes  # the kernel path
from shgrid.bake.context import VISIBILITY_REACH, bake_context
from shgrid.core import cubemap, sh
from shgrid.core.grid import Grid
from shgrid.reference import bounce as ref_bounce
from shgrid.reference import capture as ref
from shgrid.reference import tracer as ref_trace
from shgrid.scene import BakeSettings, Light, Material, Scene, Sky, Texture, box_triangles, quad_triangles
from shgrid.trace import materials
from shgrid.volume import ProbeVolume, probe_records

from conftest import RTOL_PROJECT

# t of a primary ray, float32 kernel vs float64 (as tests/test_bake_capture.py).
RTOL_T = 1e-5
# A texel value: the float32 chain of tests/test_bake_capture.py plus the material evaluation at
# float32 barycentrics. Every texture texel here is a multiple of 2⁻⁸ below 8, which half4 texels
# hold exactly, so what is left is the float32 texel coordinate (s·W − ½ with |s| ≤ 4, W ≤ 8:
# ~1e-6 of a texel) times neighbouring texels' difference (≤ 1). Measured ≤ 6e-7 here.
RTOL_TEXEL = 1e-5
# ... plus this fraction of the map's largest texel, for texels near zero.
ATOL_TEXEL_FRACTION = 1e-6
# The albedo of a shade record: one lookup as above and the factor and colour products in float32
# (albedo ≤ 1; measured ≤ 5e-7).
ATOL_ALBEDO = 1e-5
# Decisions float32 and float64 may take apart: a ray within rounding (~1e-7 of the scene) of a
# triangle's edge, a point whose alpha lies within ~1e-6 (float32 barycentrics × an alpha gradient
# of ≤ 8 per UV unit) of the MASK cutoff or whose BLEND draw lies that close to alpha, a NEAREST
# lookup that close to a texel edge, an emitter choice that close to a CDF step, a shadow ray that
# grazes a surface and ends within rounding of it. With ~1e5 primary and secondary rays per scene
# about 0.2 such rays are expected (none were seen), so at most this many ray codes, masks or
# texels may disagree per scene: a real error shows on hundreds. (Round numbers would break this:
# a column of texel-centre rays then runs exactly along an edge, so the scenes use irregular ones.)
MAX_EDGE_CASES = 2
# Secondary rays (shadow, light samples, probe visibility) start at hit points that float32 and
# float64 place ~1e-7 apart, so their BLEND coverage draws (hashes of the rays' float32 bits) are
# independent in the kernel and the mirror: the texels they touch agree in distribution only.
# Their mean difference must be within this many standard errors of zero (measured 0.4; a mirror
# whose secondary rays took the glass as opaque, or as clear, is off by 29 of them).
BLEND_SIGMAS = 5
# A bounce texel (as tests/test_bake_bounce.py): relative to the map's largest texel.
ATOL_BOUNCE_FRACTION = 1e-5


# --- scenes --------------------------------------------------------------------------------------


def half_exact(values) -> np.ndarray:
    """Values rounded to multiples of 2⁻⁸: exact in the device's half4 texels (below 8)."""
    out = (np.round(np.asarray(values, np.float64) * 256) / 256).astype(np.float32)
    assert np.array_equal(out.astype(np.float16).astype(np.float32), out)
    return out


def image(rgb, alpha) -> np.ndarray:
    """An (H, W, 4) texture image from (H, W, 3) colours and (H, W) alpha, half-exact."""
    rgb, alpha = np.asarray(rgb, np.float64), np.asarray(alpha, np.float64)
    return half_exact(np.concatenate([rgb, alpha[..., None]], axis=-1))


def khr_transform(offset, rotation, scale) -> np.ndarray:
    """KHR_texture_transform as the (2, 3) affine map: translation · rotation · scale."""
    c, s = math.cos(rotation), math.sin(rotation)
    return np.array([[scale[0] * c, scale[1] * s, offset[0]], [-scale[0] * s, scale[1] * c, offset[1]]])


def build(parts, mats, uv_sets, lights, sky, grid) -> Scene:
    """A Scene from parts [(triangles (n, 3, 3), material index, {uv set: f(points) → uv}, colour
    f(points) → RGBA or None)]: UVs and vertex colours per vertex, zeros and ones elsewhere."""
    tris = np.concatenate([p[0] for p in parts]).astype(np.float32)
    tri_material = np.concatenate([np.full(len(p[0]), p[1]) for p in parts]).astype(np.int32)
    tri_uv = np.zeros((len(tris), 3, uv_sets, 2))
    tri_color = np.ones((len(tris), 3, 4))
    first = 0
    for t, _, uvs, color in parts:
        pts = t.astype(np.float32).astype(np.float64)
        for k, f in uvs.items():
            tri_uv[first:first + len(t), :, k] = f(pts)
        if color is not None:
            tri_color[first:first + len(t)] = color(pts)
        first += len(t)
    lo, hi = tris.reshape(-1, 3).min(axis=0).astype(float), tris.reshape(-1, 3).max(axis=0).astype(float)
    return Scene(path="test.toml", name="test", triangles=tris, tri_material=tri_material, materials=list(mats),
                 lights=list(lights), sky=sky, grid=grid, grid_source="test", bake=BakeSettings().table(),
                 bounds=(lo, hi), tri_uv=tri_uv.astype(np.float32), tri_color=tri_color.astype(np.float32))


def courtyard() -> Scene:
    """A textured floor and wall, a vertex-coloured box, a MASK canopy under a point light and a
    ceiling lamp, a double-sided thin wall with four probes behind it, and past it a double-sided
    emitter with an emission texture and MASK holes, which faces away from those probes and shines
    on the floor from both sides; and a small BLEND lamp, whose sampled points shine by their alpha
    (only the few rays that hit it by chance make coverage draws)."""
    r8, c8 = np.mgrid[0:8, 0:8]
    floor_tex = Texture(image(np.stack([0.3 + 0.25 * (1 + np.sin(c8 / 1.3)), 0.4 + 0.4 * np.cos(r8 / 1.7) ** 2,
                                        np.full((8, 8), 0.35)], axis=-1), np.ones((8, 8))),
                        transform=khr_transform((0.1, 0.2), 0.3, (1.5, 1.2)), name="floor.png")
    r4, c6 = np.mgrid[0:4, 0:6]
    wall_tex = Texture(image(np.stack([0.2 + 0.1 * c6, 0.9 - 0.15 * r4, 0.3 + 0.05 * (r4 + c6)], axis=-1),
                             np.ones((4, 6))), texcoord=1, wrap=("mirror", "clamp"), nearest=True, name="wall.png")
    canopy_tex = Texture(image(np.stack([np.full((8, 8), 0.9), 0.6 + 0.3 * np.sin(r8 / 2.0) ** 2,
                                         np.full((8, 8), 0.5)], axis=-1),
                               0.5 + 0.45 * np.sin(c8 / 1.1 + 0.3) * np.cos(r8 / 1.4)), name="leaves.png")
    r4, c4 = np.mgrid[0:4, 0:4]
    glow_emit = Texture(image(np.stack([0.25 + 0.4 * c4, 1.0 + 0.1 * r4, 0.5 + 0.25 * r4], axis=-1), np.ones((4, 4))),
                        name="glow.png")
    glow_cut = Texture(image(np.ones((4, 4, 3)), np.where((r4 == 2) & (c4 >= 1), 0.0, 1.0)), name="glow_alpha.png")
    mats = [Material("floor", np.full(3, 0.8), np.zeros(3), albedo_texture=floor_tex),
            Material("wall", np.full(3, 0.9), np.zeros(3), albedo_texture=wall_tex),
            Material("box", np.ones(3), np.zeros(3)),
            Material("canopy", np.array([0.5, 0.6, 0.4]), np.zeros(3), albedo_texture=canopy_tex, alpha_mode="MASK"),
            Material("thin wall", np.array([0.55, 0.5, 0.45]), np.zeros(3), double_sided=True),
            Material("glow", np.full(3, 0.2), np.array([3.0, 2.5, 2.0]), albedo_texture=glow_cut,
                     emission_texture=glow_emit, alpha_mode="MASK", double_sided=True),
            Material("lamp", np.full(3, 0.3), np.array([4.0, 3.5, 3.0])),
            Material("tinted lamp", np.full(3, 0.3), np.array([2.0, 1.6, 1.2]), alpha=0.6, alpha_mode="BLEND")]
    box_lo, box_hi = np.array([-1.47, 0.0, 0.13]), np.array([-1.06, 0.61, 0.59])

    def box_colour(p):
        return np.concatenate([0.3 + 0.6 * (p - box_lo) / (box_hi - box_lo), np.ones(p.shape[:-1] + (1,))], axis=-1)

    parts = [
        (quad_triangles([-2.13, 0, 2.21], [4.47, 0, 0], [0, 0, -4.09]), 0,
         {0: lambda p: np.stack([0.45 * p[..., 0] + 0.1, 0.5 * p[..., 2] - 0.2], axis=-1)}, None),
        (quad_triangles([-2.13, 0, -1.53], [4.47, 0, 0], [0, 1.93, 0]), 1,
         {1: lambda p: np.stack([0.57 * p[..., 0] + 0.463, 1.31 - 0.79 * p[..., 1]], axis=-1)}, None),
        (box_triangles(box_lo, box_hi), 2, {}, box_colour),
        (quad_triangles([-1.613, 1.711, -1.172], [2.234, 0, 0], [0, 0, 2.633]), 3,                  # facing down
         {0: lambda p: np.stack([(p[..., 0] + 1.613) / 2.234, (p[..., 2] + 1.172) / 2.633], axis=-1)}, None),
        (quad_triangles([1.273, 0, -1.214], [0, 0, 2.837], [0, 1.513, 0]), 4, {}, None),            # facing -x
        (quad_triangles([1.934, 0.312, 0.666], [0, 0, -1.193], [0, 1.211, 0]), 5,                   # facing +x
         {0: lambda p: np.stack([(p[..., 2] + 0.527) / 1.193, (1.523 - p[..., 1]) / 1.211], axis=-1)}, None),
        (quad_triangles([-0.513, 2.031, -0.412], [0.833, 0, 0], [0, 0, 0.791]), 6, {}, None),        # facing down
        # High enough that no surface meets its plane (see glass()).
        (quad_triangles([0.752, 1.981, -1.013], [0.447, 0, 0], [0, 0, 0.608]), 7, {}, None),         # facing down
    ]
    lights = [Light("point", np.array([-0.43, 2.41, 0.23]), np.zeros(3), np.array([6.0, 5.0, 4.0]))]
    # Irregular numbers, so that no column of texel-centre rays runs along an edge or a texel border.
    grid = Grid((-0.871, 0.533, -0.787), (1.569, 1.187, 0.913), (2, 2, 2))   # x = 1.569: behind the thin wall
    return build(parts, mats, 2, lights, Sky(radiance=np.array([0.2, 0.3, 0.4])), grid)


def glass() -> Scene:
    """A BLEND glass pane (alpha from a texture) between a point light and the floor, in the view of
    four probes, and a lamp of constant BLEND alpha 0.5 beside them, under a sky."""
    r8, c8 = np.mgrid[0:8, 0:8]
    pane = Texture(image(np.stack([np.full((8, 8), 0.6), np.full((8, 8), 0.8), 0.7 + 0.2 * np.sin(c8 / 1.5)], axis=-1),
                         0.5 + 0.3 * np.sin(r8 / 1.3) * np.cos(c8 / 1.8)), name="glass.png")
    mats = [Material("grey", np.array([0.6, 0.55, 0.5]), np.zeros(3)),
            Material("glass", np.array([0.5, 0.6, 0.7]), np.zeros(3), albedo_texture=pane, alpha_mode="BLEND"),
            Material("tinted lamp", np.full(3, 0.2), np.array([2.5, 2.0, 1.5]), alpha=0.5, alpha_mode="BLEND")]
    # Horizontal panes only: no surface meets the lamp's plane, where float32 shadow rays that
    # graze it would end on it (a BLEND draw the float64 mirror never makes).
    parts = [
        (quad_triangles([-2.0, 0, 2.0], [4.0, 0, 0], [0, 0, -4.0]), 0, {}, None),
        (quad_triangles([-1.1, 1.3, -1.0], [2.1, 0, 0], [0, 0, 2.2]), 1,                         # facing down
         {0: lambda p: np.stack([(p[..., 0] + 1.1) / 2.1, (p[..., 2] + 1.0) / 2.2], axis=-1)}, None),
        (quad_triangles([-1.9, 1.05, -0.45], [0.55, 0, 0], [0, 0, 0.95]), 2, {}, None),          # facing down
    ]
    lights = [Light("point", np.array([0.3, 2.1, -0.2]), np.zeros(3), np.array([5.0, 5.0, 5.0]))]
    grid = Grid((-0.6, 0.7, -0.6), (0.6, 0.7, 0.6), (2, 1, 2))
    return build(parts, mats, 1, lights, Sky(radiance=np.array([0.3, 0.3, 0.35])), grid)


# (scene, settings, bricks): K = 1 in the courtyard (its bounce is compared too); K = 2 with jitter
# at S = 6 under the glass, where the primary rays' float32 directions must be the kernel's bit for
# bit for their BLEND draws to agree.
CASES = {
    "courtyard": (courtyard, dict(face_size=8, texel_samples=1, light_samples=4, seed=7), [(0, 3), (3, 8)]),
    "glass": (glass, dict(face_size=6, texel_samples=2, light_samples=4, seed=13), [(0, 4)]),
}


@pytest.fixture(scope="module", params=sorted(CASES))
def case(request):
    """A scene, its settings, the kernel's capture of every probe (bricks of uneven size) and the
    mirror's."""
    make, kw, bricks = CASES[request.param]
    scene = make()
    s = BakeSettings.from_scene(scene, bounces=1, visibility_size=0, **kw)
    n = scene.grid.count
    caps = [capture_brick(scene, s, b0, b1, True, wanted=frozenset(range(n))) for b0, b1 in bricks]
    kernel = {k: np.concatenate([c[k] for c in caps]) for k in ("total", "indirect", "second", "backface", "rays")}
    kernel["maps"] = np.stack([c["maps"][p] for c in caps for p in sorted(c["maps"])])
    kernel["maps_second"] = np.stack([c["maps_second"][p] for c in caps for p in sorted(c["maps_second"])])
    kernel["bricks"] = [c["rays"] for c in caps]
    mirror = ref.capture(scene, np.arange(n), s.face_size, s.texel_samples, s.light_samples, s.seed, True,
                         0, VISIBILITY_REACH, relocation=bake_context(scene, s).offsets)
    return request.param, scene, s, kernel, mirror


def primary_geometry(scene, s):
    """Every probe ray's geometric hit, as if no material made holes: (P, R) triangle (-1: none)."""
    n = scene.grid.count
    d = ref.probe_rays_float32(s.face_size, s.texel_samples, s.seed, np.arange(n)).reshape(-1, 3)
    o = np.repeat(bake_context(scene, s).positions, d.shape[0] // n, axis=0)
    return ref_trace.closest(scene.triangles, o, d, epsilon=ref.scene_arrays(scene).epsilon).triangle.reshape(n, -1)


def test_ray_and_shade_records(case):
    name, scene, s, kernel, mirror = case
    n = scene.grid.count
    rays = kernel["rays"]
    assert materials.pack(scene).alpha and rays.dtype.names[-1] == "shade", f"{name}: the per-hit path is on"
    code, t, mask = (rays[c].reshape(n, -1) for c in ("code", "t", "mask"))
    shade = rays["shade"].reshape(n, -1, 4)
    same = code == mirror["code"]
    assert (~same).sum() <= MAX_EDGE_CASES, f"{name}: {(~same).sum()} rays hit another triangle"
    hit = same & (code != -1)
    np.testing.assert_allclose(t[hit], mirror["t"][hit], rtol=RTOL_T, atol=0, err_msg=name)
    assert np.isinf(t[same & (code == -1)]).all()
    # Final-gather hits and the probe-visibility masks there, where no secondary ray's BLEND draw
    # decides them.
    gcode = rays["gcode"].reshape(n, -1)
    steady = same & ~mirror["blend_drawn"]
    assert (gcode[steady] != mirror["gcode"][steady]).sum() <= MAX_EDGE_CASES, f"{name}: gather hits"
    steady &= gcode == mirror["gcode"]
    assert (mask[steady] != mirror["mask"][steady]).sum() <= MAX_EDGE_CASES, f"{name}: probe-visibility masks"
    glit = steady & (gcode >= 0)
    # (Under the glass every lit gather hit depends on a BLEND draw: the courtyard checks them.)
    assert glit.any() or name == "glass", f"{name}: no steady gather hit"
    want = rays["gather"].reshape(n, -1, 9)[glit]
    np.testing.assert_allclose(want[:, 6:], mirror["gather"][glit][:, 6:], rtol=0, atol=ATOL_ALBEDO,
                               err_msg=f"{name}: gather throughput (albedo at both hits / pi)")
    assert ((mirror["gather"][glit][:, 3:6] * want[:, 3:6]).sum(axis=1) > 0.999).all(), f"{name}: gather normal side"
    # Shade records: the albedo at the hit and the side of its normal; zeros off lit hits.
    lit = same & (code >= 0)
    np.testing.assert_allclose(shade[lit][:, :3], mirror["shade"][lit][:, :3], rtol=0, atol=ATOL_ALBEDO,
                               err_msg=f"{name}: albedo at the hit")
    np.testing.assert_array_equal(shade[lit][:, 3], mirror["shade"][lit][:, 3], err_msg=f"{name}: normal side")
    np.testing.assert_array_equal(shade[code < 0], 0.0)
    # What the scenes exercise: every material is hit, and rays pass alpha holes where, without
    # materials, they would have stopped (MASK canopy and emitter; BLEND glass and lamp).
    hit_mats = set(scene.tri_material[mirror["code"][mirror["code"] >= 0]].tolist())
    assert hit_mats == set(range(len(scene.materials))), f"{name}: materials hit {sorted(hit_mats)}"
    geometric = primary_geometry(scene, s)
    alpha_mats = [i for i, m in enumerate(scene.materials) if m.alpha_mode != "OPAQUE"]
    for m in alpha_mats:
        on = (geometric >= 0) & np.isin(scene.tri_material[np.maximum(geometric, 0)], [m])
        passed = on & (mirror["code"] != geometric)
        assert 0 < passed.sum() < on.sum(), f"{name}: {scene.materials[m].name}: {passed.sum()} of {on.sum()} pass"
    if name == "courtyard":   # the backs of the double-sided thin wall and emitter are lit, facing the ray
        back = mirror["shade"][..., 3] == -1
        assert set(scene.tri_material[mirror["code"][back]].tolist()) == {4, 5}


def texel_slack(kernel_maps, mirror_maps, unsteady, name):
    """Texels outside the float32 tolerance among the steady ones (at most MAX_EDGE_CASES), and what
    they and the ``unsteady`` texels may move each probe's coefficients by: Σ of |difference| ×
    solid angle × max |Y_lm|, (P,)."""
    scale = np.abs(mirror_maps).max()
    err = np.abs(kernel_maps - mirror_maps).max(axis=-1)
    tol = RTOL_TEXEL * np.abs(mirror_maps).max(axis=-1) + ATOL_TEXEL_FRACTION * scale
    odd = (err > tol) & ~unsteady
    assert odd.sum() <= MAX_EDGE_CASES, \
        f"{name}: {odd.sum()} texels differ, worst {np.where(unsteady, 0, err / tol).max():.3g}x tolerance"
    size = int(round(math.sqrt(kernel_maps.shape[1] / 6)))
    omega = cubemap.texel_solid_angles(size).reshape(-1)
    ymax = np.abs(sh.basis(cubemap.texel_directions(size))).max()
    return (np.where(odd | unsteady, err, 0.0) * omega).sum(axis=1) * ymax


def assert_coefficients(kernel, mirror, slack, what):
    """Kernel vs mirror SH (P, 9, 3) within the projection's float32 tolerance of the largest
    coefficient, plus the per-probe slack of odd and unsteady texels."""
    tol = RTOL_PROJECT * np.abs(mirror).max() + slack[:, None, None]
    ratio = np.abs(kernel - mirror) / tol
    assert (ratio <= 1).all(), f"{what}: {ratio.max():.3g}x the tolerance at probe {np.argmax(ratio.max(axis=(1, 2)))}"


def test_texel_maps_and_coefficients(case):
    name, scene, s, kernel, mirror = case
    n, k2 = scene.grid.count, s.texel_samples ** 2
    unsteady = mirror["blend_drawn"].reshape(n, -1, k2).any(axis=2)     # texels a secondary BLEND draw touches
    slack = texel_slack(kernel["maps"], mirror["maps_total"], unsteady, name)
    assert_coefficients(kernel["total"], mirror["total"], slack, f"{name} total")
    # The indirect layer differs from the total by emission and sky alone (the same in both where the
    # ray codes agree), so the same slack holds.
    assert_coefficients(kernel["indirect"], mirror["indirect"], slack, f"{name} indirect")
    assert np.abs(mirror["indirect"]).max() > 0.05 * np.abs(mirror["total"]).max(), f"{name}: no direct light"
    slack2 = texel_slack(kernel["maps_second"], mirror["maps_second"], unsteady, f"{name} second")
    assert_coefficients(kernel["second"], mirror["second"], slack2, f"{name} second")
    assert np.abs(mirror["second"]).max() > 0.05 * np.abs(mirror["indirect"]).max(), f"{name}: no second reflection"
    if name == "courtyard":   # a few cosine rays meet the BLEND lamp
        assert unsteady.mean() < 0.05, f"{name}: {unsteady.mean():.1%} of the texels unsteady"
        return
    # Under the glass: the unsteady texels agree in distribution (mean luminance difference within
    # BLEND_SIGMAS standard errors), and there are enough of them for that to mean something.
    d = (kernel["maps"] - mirror["maps_total"])[unsteady] @ np.array([0.2126, 0.7152, 0.0722])
    se = d.std(ddof=1) / math.sqrt(len(d))
    assert len(d) > 200 and (d != 0).mean() > 0.5, f"{name}: {len(d)} unsteady texels"
    assert abs(d.mean()) <= BLEND_SIGMAS * se, f"{name}: mean difference {d.mean():.3g}, {abs(d.mean()) / se:.2g} se"


def test_backface_fraction_and_validity(case):
    name, scene, s, kernel, mirror = case
    rays_per_probe = 6 * s.face_size**2 * s.texel_samples**2
    np.testing.assert_allclose(kernel["backface"], mirror["backface"], rtol=0,
                               atol=MAX_EDGE_CASES / rays_per_probe, err_msg=name)
    assert np.array_equal(kernel["backface"] <= s.backface_threshold, mirror["backface"] <= s.backface_threshold)
    if name == "courtyard":   # the probes behind the thin wall see its back, lit: no back faces at all
        behind = scene.grid.positions().reshape(-1, 3)[:, 0] > 1.273
        back = mirror["shade"][..., 3] == -1
        assert (mirror["backface"] == 0).all() and (back[behind].mean(axis=1) > 0.2).all()


@pytest.mark.parametrize("case", ["courtyard"], indirect=True)
def test_delta_lights_through_mask_holes(case):
    # The host adds the point light at the probes with one shadow ray each, which skips alpha holes:
    # the mirror's shadow rays are the same float32 rays, so the decisions agree exactly.
    name, scene, s, kernel, mirror = case
    positions = scene.grid.positions().reshape(-1, 3)
    tracer = bake_context(scene, s).lighting.tracer
    got = delta_lights_at_probes(scene, tracer, positions)
    want = ref.delta_lights(scene, positions)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=0)
    lit = np.abs(want).max(axis=(1, 2)) > 0
    assert 0 < lit.sum() < len(lit), "some probes see the light through the canopy's holes, some do not"


@pytest.mark.parametrize("case", ["courtyard"], indirect=True)
def test_bounce_pass_reads_the_gather_records(case):
    # One bounce from the capture's indirect volume: the kernel and the mirror read the same gather
    # records (throughput from the textured albedos at both hits, lit backs of double-sided surfaces).
    name, scene, s, kernel, mirror = case
    validity = (kernel["backface"] <= s.backface_threshold).astype(np.float64)
    coeffs = kernel["indirect"]
    nearest = ProbeVolume.from_probes(scene.grid, coeffs, validity).nearest_valid
    records = probe_records(coeffs, validity)
    omega = cubemap.texel_solid_angles(s.face_size).reshape(-1)
    ymax = np.abs(sh.basis(cubemap.texel_directions(s.face_size))).max()
    for (b0, b1), r in zip(CASES[name][2], kernel["bricks"]):
        g, maps = bounce_brick(scene, s, b0, b1, r, records, nearest, wanted=frozenset(range(b0, b1)))
        kernel_maps = np.stack([maps[p] for p in range(b0, b1)])
        m = ref_bounce.bounce(scene, coeffs.astype(np.float32), validity.astype(np.float32), nearest,
                              r["gcode"].reshape(b1 - b0, -1), r["mask"].reshape(b1 - b0, -1),
                              r["gather"].reshape(b1 - b0, -1, 9), s.face_size, s.texel_samples)
        scale = np.abs(m["maps"]).max()
        err = np.abs(kernel_maps - m["maps"]).max(axis=-1)
        odd = err > ATOL_BOUNCE_FRACTION * scale
        assert odd.sum() <= MAX_EDGE_CASES, f"[{b0}, {b1}): {odd.sum()} texels, worst {err.max() / scale:.3g}"
        slack = (np.where(odd, err, 0.0) * omega).sum(axis=1) * ymax
        tol = RTOL_PROJECT * np.abs(m["coeffs"]).max() + slack[:, None, None]
        assert (np.abs(g[:, 0] - m["coeffs"]) <= tol).all(), f"[{b0}, {b1}) coefficients"
        assert np.abs(m["coeffs"]).max() > 0.01 * np.abs(coeffs).max(), "the bounce is more than rounding"
