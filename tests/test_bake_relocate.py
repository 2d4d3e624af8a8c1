"""Probe relocation (shgrid/bake/relocate.py): probes in geometry move out within their cell, probes
in free space stay, the offsets stay in bounds and are the same however the bake runs; the moved
probes' bounces match the float64 mirror."""

import numpy as np
import pytest

from shgrid.bake import BakeSettings, RunOptions, bake
from shgrid.bake import relocate
from shgrid.bake.bounce import bounce_brick
from shgrid.bake.capture import capture_brick
from shgrid.bake.context import bake_context
from shgrid.reference import bounce as ref_bounce
from shgrid.reference import tracer as ref_trace
from shgrid.scene import load_scene
from shgrid.trace.tracer import Tracer
from shgrid.volume import ProbeVolume, probe_records
from shgrid.volume.info import fibonacci_directions

from conftest import RTOL_PROJECT, write_scene

# An open room (a floor) and a 0.6 m thick wall block on its east side: the grid's probes at x = 2
# stand inside the block, 0.25 m from its west face, which the lattice (0.45 m) reaches.
ROOM = """
[[material]]
name = "grey"
albedo = [0.5, 0.5, 0.5]
[[object]]
shape = "quad"
corner = [-1, 0, 2]
edge1 = [2.75, 0, 0]
edge2 = [0, 0, -4]
material = "grey"
[[object]]
shape = "box"
min = [1.75, 0, -2]
max = [2.35, 2, 2]
material = "grey"
[sky]
radiance = [1, 0.9, 0.8]
[grid]
min = [0, 0.5, -1]
max = [2, 1.5, 1]
dims = [3, 2, 3]
"""
SETTINGS = dict(face_size=6, bounces=2, light_samples=2, seed=7, visibility_size=4)


@pytest.fixture(scope="module")
def room(tmp_path_factory):
    return load_scene(write_scene(tmp_path_factory.mktemp("room"), ROOM))


def test_probes_in_the_wall_move_out_and_become_valid(room):
    s = BakeSettings.from_scene(room, **SETTINGS)
    fixed, fixed_report = bake(room, BakeSettings.from_scene(room, **SETTINGS, relocate=False))
    vol, report = bake(room, s)
    inside = room.grid.positions()[..., 0] == 2.0                    # (nz, ny, nx): the x = 2 column
    assert (fixed.validity[inside] == 0).all() and (fixed.validity[~inside] == 1).all()
    assert (vol.validity == 1).all() and report.invalid_probes == 0
    assert report.relocated_probes == int(inside.sum()) == vol.relocated.sum() and vol.meta["relocated_probes"] == 6
    # Out through the nearer (west) face, within the cell, and nowhere else.
    moved = vol.relocation[inside]
    limit = relocate.MAX_SHIFT * room.grid.spacing
    assert (np.abs(vol.relocation) <= limit + 1e-6).all()
    assert (moved[:, 0] < -(2.0 - 1.75)).all() and not vol.relocation[~inside].any()
    np.testing.assert_allclose(vol.probe_positions(), room.grid.positions().reshape(-1, 3)
                               + vol.relocation.reshape(-1, 3))
    # The same bits whatever the brick size, and again.
    again, _ = bake(room, s, RunOptions(brick_probes=4))
    for a, b in ((vol.coeffs, again.coeffs), (vol.relocation, again.relocation), (vol.visibility, again.visibility)):
        assert np.array_equal(a, b)
    assert fixed.relocation is None and not fixed_report.relocated_probes


def test_free_space_probes_stay(tmp_path):
    scene = load_scene(write_scene(tmp_path, ROOM.replace("min = [0, 0.5, -1]", "min = [-0.5, 0.5, -1]")
                                   .replace("max = [2, 1.5, 1]", "max = [1, 1.5, 1]")))
    ctx = bake_context(scene, BakeSettings.from_scene(scene, **SETTINGS))
    assert not ctx.offsets.any()
    np.testing.assert_array_equal(ctx.positions, scene.grid.positions().reshape(-1, 3))


def test_probe_tests_match_brute_force(room):
    # Back-face fraction and clearance against the float64 brute-force tracer, on the same rays.
    tracer = Tracer(room.triangles)
    p = np.array([[2.0, 1.0, 0.0], [1.2, 1.0, 0.3], [0.0, 0.05, 0.0]])
    back, clear = relocate.probe_tests(room, tracer, p)
    d = fibonacci_directions(relocate.TEST_RAYS)
    h = ref_trace.closest(room.triangles, np.repeat(p, len(d), axis=0), np.tile(d, (len(p), 1)),
                          epsilon=tracer.epsilon)
    hit = h.triangle.reshape(len(p), -1) >= 0
    front = h.front.reshape(len(p), -1)
    np.testing.assert_allclose(back, (hit & ~front).mean(axis=1))
    np.testing.assert_allclose(clear, np.where(hit & front, h.t.reshape(len(p), -1), np.inf).min(axis=1), rtol=1e-5)
    assert back[0] == 1.0 and back[1] == 0.0 and clear[2] == pytest.approx(0.05, rel=0.05)


def test_candidates_stay_in_the_cell():
    c = relocate.candidate_offsets([0.4, 0.0, 1.0])
    assert len(c) == relocate.CANDIDATES ** 2 and (c[:, 1] == 0).all()
    assert (np.abs(c[:, 0]) <= 0.45 * 0.4 + 1e-12).all() and (np.abs(c[:, 2]) <= 0.45 + 1e-12).all()
    assert (np.linalg.norm(c, axis=1) == 0).sum() == 1


def test_bounce_of_moved_probes_matches_mirror(room):
    # The bounces read the volume at the final-gather hits the capture recorded from the moved
    # probes (and blend the probes that see them from their moved positions), as the mirror does.
    s = BakeSettings.from_scene(room, **SETTINGS)
    ctx = bake_context(room, s)
    n = room.grid.count
    cap = capture_brick(room, s, 0, n, True)
    validity = (cap["backface"] <= s.backface_threshold).astype(np.float64)
    nearest = ProbeVolume.from_probes(room.grid, cap["indirect"], validity).nearest_valid
    g, _ = bounce_brick(room, s, 0, n, cap["rays"], probe_records(cap["indirect"], validity), nearest)
    r = cap["rays"]
    m = ref_bounce.bounce(room, cap["indirect"].astype(np.float32), validity.astype(np.float32), nearest,
                          r["gcode"].reshape(n, -1), r["mask"].reshape(n, -1), r["gather"].reshape(n, -1, 9),
                          s.face_size, s.texel_samples)
    scale = np.abs(m["coeffs"]).max()
    assert scale > 0 and ctx.offsets.any()
    np.testing.assert_allclose(g[:, 0], m["coeffs"], rtol=0, atol=10 * RTOL_PROJECT * scale)
