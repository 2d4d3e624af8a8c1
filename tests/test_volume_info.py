"""What ``shgrid info`` reports (shgrid/volume/info.py)."""

import json

import numpy as np
import pytest

from shgrid import cli
from shgrid.volume import ProbeVolume, fibonacci_directions

from conftest import random_volume


def test_info_counts(rng):
    c = rng.standard_normal((3, 3, 3, 9, 3)) * 0.1
    c[..., 0, :] += 6.0
    c[1, 1, 1] = 0
    c[1, 1, 1, 0, :] = 1.0
    c[1, 1, 1, 3, :] = 3.0  # strong L11: irradiance negative toward -x
    v = np.ones((3, 3, 3))
    v[0, 0, 0] = 0
    info = ProbeVolume(c, (0, 0, 0), (1, 1, 1), validity=v).info()
    assert info["probes"] == 27 and info["invalid_probes"] == 1
    assert info["probes_with_negative_irradiance"] == 1
    assert info["irradiance_min"][0] < 0
    assert info["layers"] == ["total"]


def test_fibonacci_directions_are_unit_and_balanced():
    d = fibonacci_directions(1000)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-12)
    # Nearly uniform: the lattice's mean direction is 1.3e-5 at N = 1000; a clumped set is off by O(0.1).
    np.testing.assert_allclose(d.mean(axis=0), 0.0, atol=1e-4)


def test_cli_info(tmp_path, rng, capsys):
    path = tmp_path / "vol.exr"
    random_volume(rng).save(path)
    assert cli.main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "5 x 4 x 3 = 60 probes" in out and "invalid" in out
    assert cli.main(["info", str(path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["probes"] == 60


def test_info_shows_relocated_probes(tmp_path, rng, capsys):
    base = random_volume(rng)                                 # 5 x 4 x 3 over a 1 m box
    r = np.zeros(base.grid.shape + (3,))
    r[0, 1, 2] = [0.3 * base.grid.spacing[0], 0, 0]
    r[2, 3, 4] = [0, -0.45 * base.grid.spacing[1], 0.1 * base.grid.spacing[2]]
    v = np.ones(base.grid.shape)
    v[2, 3, 4] = 0
    vol = ProbeVolume(base.coeffs, base.grid.bounds_min, base.grid.bounds_max, v, relocation=r)
    info = vol.info()
    assert info["relocated_probes"] == 2 and info["relocated_invalid"] == 1
    assert info["max_relocation"] == pytest.approx(0.45, abs=1e-6) and info["layers"] == ["total", "relocation"]
    path = tmp_path / "moved.exr"
    vol.save(path)
    assert cli.main(["info", str(path)]) == 0
    assert "relocated     2 probes moved off their grid point by the bake (1 still invalid), at most 0.45 x the " \
           "spacing" in capsys.readouterr().out
    assert random_volume(rng).info()["relocated_probes"] == 0


def test_cli_info_reports_the_bake_noise_and_rays_per_probe(tmp_path, rng, capsys):
    path = tmp_path / "vol.exr"
    random_volume(rng, meta={"noise": {"median": 0.0123, "p90": 0.0456, "of_total": 0.02},
                             "traced_rays": 60 * 5000}).save(path)
    assert cli.main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "noise         1.23 % median, 4.56 % p90" in out and "rays          5,000 traced per probe" in out
    bad = tmp_path / "bad.exr"
    random_volume(rng, meta={"noise": "loud", "traced_rays": True}).save(bad)   # not a bake's: no such lines
    assert cli.main(["info", str(bad)]) == 0
    out = capsys.readouterr().out
    assert "  noise " not in out and "traced per probe" not in out
