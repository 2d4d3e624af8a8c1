"""Query options (shgrid/volume/options.py): the windows, and QueryOptions' checks, one line each."""

import dataclasses

import numpy as np
import pytest

from shgrid.core.errors import ShgridError
from shgrid.core.grid import Grid
from shgrid.volume import QueryOptions, window_factors
from shgrid.volume.options import default_normal_offset


def test_window_factors():
    assert window_factors("none") == (1.0, 1.0)
    assert window_factors("hann") == pytest.approx((0.75, 0.25))
    assert window_factors("lanczos") == pytest.approx((0.826993, 0.413497), abs=1e-6)
    with pytest.raises(ShgridError, match=r"unknown window 'gauss': use one of none, hann, lanczos"):
        window_factors("gauss")
    with pytest.raises(ShgridError, match=r"window width must be a positive number, got -1"):
        window_factors("hann", -1)


SCENE = object()  # stands for a loaded level: the checks only ask whether there is one


@pytest.mark.parametrize("kw, pattern", [
    (dict(quantity="flux"), r"unknown quantity 'flux': use one of irradiance, radiosity, radiance"),
    (dict(quantity="radiosity"), r"radiosity needs an albedo \(ρ\), e\.g\. albedo=\(0\.8, 0\.8, 0\.8\)"),
    (dict(quantity="radiance", albedo=(0.5, -0.1, 0.5)), r"albedo must be 3 non-negative numbers or one per point"),
    (dict(quantity="radiance", albedo=(0.5, 0.5)), r"albedo .* got shape \(2,\)"),
    (dict(window="gauss"), r"unknown window 'gauss'"),
    (dict(normal_offset=float("nan")), r"normal offset must be finite, got nan"),
    (dict(leak="walls"), r"unknown leak mode 'walls': use one of none, validity, visibility, trace"),
    (dict(leak="trace"), r"leak mode 'trace' needs the scene \(--scene SCENE\)"),
    (dict(direct="sun"), r"unknown direct mode 'sun': use one of volume, exact"),
    (dict(direct="exact"), r"direct light 'exact' needs the scene \(--scene SCENE\)"),
    (dict(direct="exact", scene=SCENE, layer="indirect"), r"uses the indirect layer itself; leave the layer at total"),
    (dict(direct="exact", scene=SCENE, direct_samples=0), r"direct samples must be a whole number >= 1, got 0"),
    (dict(layer="direct"), r"unknown layer 'direct': use total or indirect"),
])
def test_refused(kw, pattern):
    with pytest.raises(ShgridError, match=pattern):
        QueryOptions(**kw)


def test_fields_and_keywords():
    o = QueryOptions(quantity="radiance", albedo=[0.2, 0.4, 0.6], window="hann", normal_offset=1)
    assert o.sigma == pytest.approx((0.75, 0.25))
    assert isinstance(o.normal_offset, float) and o.normal_offset == 1.0
    np.testing.assert_array_equal(o.albedo_factor(7), np.array([0.2, 0.4, 0.6]) / np.pi)
    assert QueryOptions().albedo_factor(7) is None
    assert o.keywords("window", "layer") == {"window": "hann", "layer": "total"}
    assert set(o.keywords()) == {"quantity", "albedo", "window", "window_width", "clamp_negative", "normal_offset",
                                 "layer", "leak", "scene", "direct", "direct_samples", "seed", "half"}
    with pytest.raises(dataclasses.FrozenInstanceError):
        o.window = "none"
    assert QueryOptions(direct="exact", scene=SCENE).source_layer == "indirect"


class _Volume:
    """What resolve reads of a volume."""

    def __init__(self, visibility=None, indirect=None):
        self.grid = Grid((0, 0, 0), (1, 2, 4), (3, 3, 3))  # spacings 0.5, 1, 2
        self.visibility, self.indirect = visibility, indirect


def test_resolve():
    plain, layered = _Volume(), _Volume(visibility=np.zeros(1), indirect=np.zeros(1))
    assert QueryOptions().resolve(plain).leak == "validity"
    assert QueryOptions().resolve(layered).leak == "visibility"
    assert QueryOptions(scene=SCENE).resolve(plain).leak == "trace"
    assert QueryOptions(leak="none", scene=SCENE).resolve(layered).leak == "none"
    assert QueryOptions().resolve(plain).normal_offset == pytest.approx(0.05) == default_normal_offset(plain.grid)
    assert QueryOptions(normal_offset=0.0).resolve(plain).normal_offset == 0.0
    with pytest.raises(ShgridError, match=r"leak mode 'visibility' needs the volume's visibility layer"):
        QueryOptions(leak="visibility").resolve(plain)
    with pytest.raises(ShgridError, match=r"direct light 'exact' needs the volume's indirect\. layer"):
        QueryOptions(direct="exact", scene=SCENE).resolve(plain)
    assert default_normal_offset(Grid((0, 0, 0), (0, 0, 0), (1, 1, 1))) == 0.0


def test_from_keywords():
    o = QueryOptions(window="lanczos")
    assert QueryOptions.from_keywords(o, window="none", seed=0) is o  # defaults are not "given"
    assert QueryOptions.from_keywords(None, window="hann").window == "hann"
    with pytest.raises(ShgridError, match=r"not both \(got options and seed, window\)"):
        QueryOptions.from_keywords(o, window="hann", seed=3)
    with pytest.raises(ShgridError, match=r"options must be a QueryOptions, got dict"):
        QueryOptions.from_keywords({"window": "hann"})
