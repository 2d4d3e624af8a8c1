"""The baker's bounce pass (kernels/bounce.cl + volume_sample.h) vs its float64 mirror
(shgrid.reference.bounce) with the same ray records and seeds, and 2 to 4 bounces of the whole
bake vs the mirrors' chain (shgrid.reference.capture, then shgrid.reference.bounce)."""

import numpy as np
import pytest

from shgrid.bake import BakeSettings, bake
from shgrid.bake.bounce import bounce_brick
from shgrid.bake.capture import capture_brick  # the kernel path
from shgrid.core import cubemap, sh
from shgrid.reference import bounce as ref_bounce
from shgrid.reference import capture as ref_capture
from shgrid.scene import load_scene
from shgrid.volume import ProbeVolume, probe_records

from conftest import RTOL_PROJECT

# A bounce texel: K² rays × (a blend of 8 probes' 27 coefficients, renormalised, and a 9-term
# irradiance) in float32, on coefficients of mixed sign; relative to the map's largest texel
# (cancellation makes single texels' relative error meaningless). Measured ≤ 1.5e-7.
ATOL_BOUNCE_FRACTION = 1e-5
# A hit point within float32 rounding (~1e-7 of the scene) of a cell face may fall in the other
# cell, whose visible and valid probes blend differently; about 1e-3 such texels are expected here,
# none were seen. At most this many texels may differ; a real error shows on hundreds.
MAX_EDGE_CASES = 2

# A hall: floor and ceiling, a wall between the first and second columns of probes (probes see
# hits on the wall's other side only through the cell's mask), a closed crate around probe 2
# (invalid; at a corner of the grid, where clamped hits weigh it alone), a ceiling lamp, a point
# light and a dim sky through the open sides.
HALL = """
[[material]]
name = "grey"
albedo = [0.7, 0.6, 0.5]
[[material]]
name = "lamp"
albedo = [0.4, 0.4, 0.4]
emission = [3, 3, 2.5]
[[object]]
shape = "quad"
corner = [-2.3, 0, 2.1]
edge1 = [4.7, 0, 0]
edge2 = [0, 0, -4.03]
material = "grey"
[[object]]
shape = "quad"
corner = [-2.3, 1.93, 2.1]
edge1 = [0, 0, -4.03]
edge2 = [4.7, 0, 0]
material = "grey"
[[object]]
shape = "box"
min = [-0.417, 0.0, -1.53]
max = [-0.287, 1.93, 0.61]
material = "grey"
[[object]]
shape = "box"
min = [1.03, 0.19, -0.83]
max = [1.24, 0.43, -0.61]
material = "grey"
[[object]]
shape = "quad"
corner = [0.21, 1.92, 0.47]
edge1 = [0, 0, -0.71]
edge2 = [0.83, 0, 0]
material = "lamp"
[[light]]
type = "point"
position = [-1.31, 1.21, 0.37]
intensity = [2, 2, 2]
[sky]
radiance = [0.05, 0.07, 0.1]
[grid]
min = [-1.07, 0.31, -0.73]
max = [1.13, 1.17, 0.89]
dims = [3, 2, 2]
"""
# Relocation off: the hall's invalid probe is what makes hits fall back to the nearest valid probe
# (test_bake_relocate.py covers the bounce of moved probes).
SETTINGS = dict(face_size=4, texel_samples=2, light_samples=2, seed=3, visibility_size=0, relocate=False)


@pytest.fixture(scope="module")
def hall(tmp_path_factory):
    """The scene, its settings and the kernel's capture (ray records, validity) of every probe."""
    tmp = tmp_path_factory.mktemp("hall")
    path = tmp / "hall.toml"
    path.write_text("# right-handed, y-up, metres\n" + HALL)
    scene = load_scene(path)
    s = BakeSettings.from_scene(scene, bounces=2, **SETTINGS)
    n = scene.grid.count
    bricks = [(0, 7), (7, n)]
    caps = [capture_brick(scene, s, b0, b1, True) for b0, b1 in bricks]
    rays = [c["rays"] for c in caps]
    backface = np.concatenate([c["backface"] for c in caps])
    indirect = np.concatenate([c["indirect"] for c in caps])
    return scene, s, bricks, rays, backface, indirect


def previous_volume(kind, scene, s, backface, indirect, rng):
    """(coeffs (N, 9, 3), validity (N,)) of a previous indirect volume."""
    if kind == "capture":  # what the bake's first bounce reads
        return indirect, (backface <= s.backface_threshold).astype(np.float64)
    # Random coefficients of both signs, fractional validity, and the first two columns of probes
    # invalid: hits in the first cell fall back to the nearest valid probe.
    n = scene.grid.count
    coeffs = rng.normal(0.0, 0.3, (n, 9, 3))
    coeffs[:, 0] += 1.0
    validity = rng.uniform(0.4, 1.0, n)
    validity[np.arange(n) % scene.grid.dims[0] < 2] = 0.0
    return coeffs, validity


@pytest.mark.parametrize("kind", ["capture", "random"])
def test_bounce_pass_matches_mirror(hall, kind, rng):
    scene, s, bricks, rays, backface, indirect = hall
    coeffs, validity = previous_volume(kind, scene, s, backface, indirect, rng)
    nearest = ProbeVolume.from_probes(scene.grid, coeffs, validity).nearest_valid
    records = probe_records(coeffs, validity)
    paths = set()
    omega = cubemap.texel_solid_angles(s.face_size).reshape(-1)
    ymax = np.abs(sh.basis(cubemap.texel_directions(s.face_size))).max()
    for (b0, b1), r in zip(bricks, rays):
        g, maps = bounce_brick(scene, s, b0, b1, r, records, nearest, wanted=frozenset(range(b0, b1)))
        kernel_maps = np.stack([maps[p] for p in range(b0, b1)])
        m = ref_bounce.bounce(scene, coeffs.astype(np.float32), validity.astype(np.float32), nearest,
                              r["gcode"].reshape(b1 - b0, -1), r["mask"].reshape(b1 - b0, -1),
                              r["gather"].reshape(b1 - b0, -1, 9), s.face_size, s.texel_samples)
        scale = np.abs(m["maps"]).max()
        err = np.abs(kernel_maps - m["maps"]).max(axis=-1)
        odd = err > ATOL_BOUNCE_FRACTION * scale
        assert odd.sum() <= MAX_EDGE_CASES, f"{kind} [{b0}, {b1}): {odd.sum()} texels, worst {err.max() / scale:.3g}"
        # Coefficients: the projection's tolerance, plus what odd texels may move them by (their
        # difference × solid angle × the largest |Y_lm|).
        slack = (np.where(odd, err, 0.0) * omega).sum(axis=1) * ymax
        tol = RTOL_PROJECT * np.abs(m["coeffs"]).max() + slack[:, None, None]
        assert (np.abs(g[:, 0] - m["coeffs"]) <= tol).all(), f"{kind} [{b0}, {b1}) coefficients"
        paths.update(np.unique(m["path"]).tolist())
    # Every way of blending occurs: from the valid probes that see a hit, from the cell's valid probes
    # (none sees it), from the nearest valid probe (none of those with weight is valid).
    assert {0, 1, 2} <= paths, paths


@pytest.mark.parametrize("bounces", [2, 3, 4])
def test_bake_bounces_match_the_mirrors(hall, bounces):
    # Reflections 1 and 2 come from the capture (2: through the final-gather rays); every bounce
    # pass gathers the volume of reflections 1..m at the gather hits, giving 3..m + 2: 3 = 1 + 2 +
    # G(1), 4 = 1 + 2 + G(1 + 2).
    scene, s, *_ = hall
    vol, report = bake(scene, BakeSettings.from_scene(scene, bounces=bounces, **SETTINGS))
    n = scene.grid.count
    cap = ref_capture.capture(scene, np.arange(n), s.face_size, s.texel_samples, s.light_samples, s.seed, True)
    validity = (cap["backface"] <= s.backface_threshold).astype(np.float64)
    ind = cap["indirect"] + (cap["second"] if bounces % 2 == 0 else 0)
    g = np.zeros_like(ind)
    if bounces > 2:
        nearest = ProbeVolume.from_probes(scene.grid, ind, validity).nearest_valid
        g = ref_bounce.bounce(scene, ind, validity, nearest, cap["gcode"], cap["mask"], cap["gather"],
                              s.face_size, s.texel_samples)["coeffs"]
        ind = cap["indirect"] + cap["second"] + g
    deltas = ref_capture.delta_lights(scene, scene.grid.positions().reshape(-1, 3))
    total = cap["total"] - cap["indirect"] + ind + deltas
    assert vol.validity.reshape(-1).tolist() == validity.tolist() and report.invalid_probes == 1
    assert report.bounces == bounces
    np.testing.assert_allclose(vol.coeffs.reshape(-1, 9, 3), total, rtol=0, atol=RTOL_PROJECT * np.abs(total).max())
    np.testing.assert_allclose(vol.indirect.reshape(-1, 9, 3), ind, rtol=0, atol=RTOL_PROJECT * np.abs(ind).max())
    assert np.abs(cap["second"]).max() > 0.05 * np.abs(ind).max()    # the second reflection is more than rounding
    if bounces > 2:
        assert np.abs(g).max() > 0.01 * np.abs(ind).max()            # so is the bounce
