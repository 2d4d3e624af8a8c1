"""Queries (shgrid/volume/query.py ↔ kernels/query.cl ↔ shgrid/reference/query.py): kernel vs float64
mirror vs SciPy, closed forms, chunking, errors, the options object, ``shgrid query``."""

import re

import numpy as np
import pytest

from shgrid import cli
from shgrid.core import sh
from shgrid.core.errors import ShgridError
from shgrid.volume import ProbeVolume, QueryOptions

from conftest import random_points, random_volume

# float32 kernel vs float64 mirror: interpolation and the polynomial on O(10) values.
ATOL_QUERY = 2e-5
RTOL_QUERY = 2e-5


def assert_matches_reference(vol, got, expected, p, n, case="", offset=None):
    """Kernel vs float64 mirror, with the error that float32 grid coordinates allow.

    Weights come from float32 positions: an absolute error of ~1e-6 cell in a weight becomes a
    relative error of 1e-6/Σw after renormalisation, times coefficient differences of O(10) here.
    Where Σw is 0 the nearest valid probe is taken and only ATOL/RTOL apply.
    """
    from shgrid.reference.query import query

    off = vol.default_normal_offset() if offset is None else offset
    *_, wsum = query(vol.coeffs, vol.validity, vol.nearest_valid, vol.grid, p, n, off, return_weight_sum=True)
    renorm = np.where(wsum > 0, 1e-5 / np.maximum(wsum, 1e-30), 0.0)[:, None]
    err = np.abs(got - expected)
    bound = ATOL_QUERY + RTOL_QUERY * np.abs(expected) + renorm
    worst = np.unravel_index(np.argmax(err / bound), err.shape)
    assert (err <= bound).all(), (f"{case}: point {worst[0]}: {got[worst]} vs {expected[worst]} "
                                  f"(weight sum {wsum[worst[0]]:.3g})")


def test_reference_matches_scipy_trilinear(rng):
    from scipy.interpolate import RegularGridInterpolator

    vol = random_volume(rng, invalid=0.0, partial=0.0)
    g = vol.grid
    axes = [np.linspace(a, b, n) for a, b, n in zip(g.bounds_min, g.bounds_max, g.dims)]
    interp = RegularGridInterpolator((axes[2], axes[1], axes[0]), vol.coeffs.astype(np.float64))
    p, n = random_points(rng, vol, 500, margin=0.0)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    expected = sh.irradiance_sum(interp(p[:, ::-1]), n)
    got = vol.irradiance(p, n, normal_offset=0.0, reference=True)
    np.testing.assert_allclose(got, expected, atol=1e-10)


@pytest.mark.parametrize("dims", [(5, 4, 3), (1, 3, 1), (2, 1, 4), (1, 1, 1), (7, 7, 7)])
@pytest.mark.parametrize("window", ["none", "hann", "lanczos"])
def test_kernel_matches_reference(dims, window, rng):
    vol = random_volume(rng, dims=dims)
    p, n = random_points(rng, vol, 3000)
    a, oa = vol.irradiance(p, n, window=window, return_outside=True)
    b, ob = vol.irradiance(p, n, window=window, reference=True, return_outside=True)
    assert oa == ob > 0
    assert_matches_reference(vol, a, b, p, n, f"dims={dims} window={window}")


def test_clamp_negative(rng):
    vol = random_volume(rng, dc=0.0)  # plenty of negative irradiance
    p, n = random_points(rng, vol, 2000)
    plain = vol.irradiance(p, n)
    clamped = vol.irradiance(p, n, clamp_negative=True)
    assert (plain < 0).any()
    np.testing.assert_array_equal(clamped, np.maximum(plain, 0))
    assert_matches_reference(vol, clamped, vol.irradiance(p, n, clamp_negative=True, reference=True), p, n)


def test_constant_sky_gives_pi_l_everywhere(rng):
    c = np.zeros((3, 4, 5, 9, 3))
    c[..., 0, :] = 2 * np.sqrt(np.pi) * np.array([0.2, 0.3, 0.5])
    vol = ProbeVolume(c, (0, 0, 0), (4, 3, 2))
    p, n = random_points(rng, vol, 1000)
    np.testing.assert_allclose(vol.irradiance(p, n), np.broadcast_to(np.pi * np.array([0.2, 0.3, 0.5]), (1000, 3)),
                               rtol=1e-6)


def test_invalid_probes_are_left_out():
    c = np.zeros((2, 2, 2, 9, 3))
    c[..., 0, :] = 2 * np.sqrt(np.pi)            # radiance 1 everywhere ...
    c[0, 0, 0, 0, :] = 2 * np.sqrt(np.pi) * 100  # ... but one bad probe sees 100
    v = np.ones((2, 2, 2))
    v[0, 0, 0] = 0
    vol = ProbeVolume(c, (0, 0, 0), (1, 1, 1), validity=v)
    e = vol.irradiance([[0.1, 0.1, 0.1]], [[0, 1, 0]], normal_offset=0.0)
    np.testing.assert_allclose(e, np.pi, rtol=1e-6)


def test_nearest_valid_probe_when_the_whole_cell_is_invalid():
    nx = 6
    c = np.zeros((1, 1, nx, 9, 3))
    c[..., 0, :] = 2 * np.sqrt(np.pi) * np.arange(1, nx + 1)[:, None]
    v = np.array([[[1, 0, 0, 0, 0, 1.0]]])
    vol = ProbeVolume(c, (0, 0, 0), (5, 0, 0), validity=v)
    # x = 1.6: cell 1-2, both invalid; nearest corner 2, whose nearest valid probe is 0 (dist 2 vs 3).
    for x, probe in [(1.6, 0), (3.4, 5)]:
        for reference in (False, True):
            e = vol.irradiance([[x, 0, 0]], [[0, 1, 0]], normal_offset=0.0, reference=reference)
            np.testing.assert_allclose(e, np.pi * (probe + 1), rtol=1e-6, err_msg=f"x={x} ref={reference}")


def test_quantities_and_normal_offset(rng):
    vol = random_volume(rng)
    p, n = random_points(rng, vol, 100, margin=0.0)
    e = vol.irradiance(p, n)
    rho = np.array([0.2, 0.5, 0.9])
    np.testing.assert_allclose(vol.irradiance(p, n, quantity="radiosity", albedo=rho), e * rho, rtol=1e-6)
    np.testing.assert_allclose(vol.irradiance(p, n, quantity="radiance", albedo=rho), e * rho / np.pi, rtol=1e-6)
    assert vol.default_normal_offset() == pytest.approx(0.1 * 0.5)
    # An offset moves the sample point: it equals a query at the moved point without one.
    nn = n / np.linalg.norm(n, axis=1, keepdims=True)
    inside = vol.irradiance(p, n, normal_offset=0.05)
    moved = vol.irradiance(p + 0.05 * nn, n, normal_offset=0.0)
    np.testing.assert_allclose(inside, moved, atol=ATOL_QUERY)


def test_per_point_albedo(rng):
    vol = random_volume(rng)
    p, n = random_points(rng, vol, 50)
    rho = rng.uniform(0, 1, (50, 3))
    e = vol.irradiance(p, n, reference=True)
    np.testing.assert_allclose(vol.irradiance(p, n, quantity="radiosity", albedo=rho, reference=True), e * rho,
                               rtol=1e-12)
    with pytest.raises(ShgridError, match=r"albedo must be 3 non-negative numbers or one per point, got shape \(49, 3\)"):
        vol.irradiance(p, n, quantity="radiosity", albedo=rho[:49])


def test_options_object_gives_the_keywords_result(rng):
    vol = random_volume(rng)
    p, n = random_points(rng, vol, 500)
    kw = dict(quantity="radiance", albedo=(0.3, 0.6, 0.9), window="hann", clamp_negative=True, normal_offset=0.02)
    for reference in (False, True):
        np.testing.assert_array_equal(vol.irradiance(p, n, options=QueryOptions(**kw), reference=reference),
                                      vol.irradiance(p, n, reference=reference, **kw), err_msg=f"ref={reference}")
    with pytest.raises(ShgridError, match=r"either as options=QueryOptions\(\.\.\.\) or as keywords, not both "
                                          r"\(got options and window\)"):
        vol.irradiance(p, n, options=QueryOptions(), window="hann")


def test_query_errors(rng):
    vol = random_volume(rng)
    p = np.zeros((4, 3))
    n = np.ones((4, 3))
    p[2, 1] = np.nan
    with pytest.raises(ShgridError, match=r"position at row 2 is not finite"):
        vol.irradiance(p, n)
    n[1] = 0
    with pytest.raises(ShgridError, match=r"normal at index 1 is zero-length"):
        vol.irradiance(np.zeros((4, 3)), n)
    with pytest.raises(ShgridError, match=r"radiance needs an albedo"):
        vol.irradiance(np.zeros((1, 3)), np.ones((1, 3)), quantity="radiance")
    with pytest.raises(ShgridError, match=r"no indirect\. layer"):
        vol.irradiance(np.zeros((1, 3)), np.ones((1, 3)), layer="indirect")
    with pytest.raises(ShgridError, match=r"positions have shape \(3,\), expected \(N, 3\) numbers"):
        vol.irradiance(np.zeros(3), np.ones(3))
    with pytest.raises(ShgridError, match=r"give one normal per position"):
        vol.irradiance(np.zeros((2, 3)), np.ones((3, 3)))


def test_million_points_chunked(rng, monkeypatch):
    import shgrid.volume.query as query_mod

    monkeypatch.setattr(query_mod, "QUERY_CHUNK", 1000)
    vol = random_volume(rng)
    p, n = random_points(rng, vol, 4321)
    a, oa = vol.irradiance(p, n, return_outside=True)
    b, ob = vol.irradiance(p, n, reference=True, return_outside=True)
    assert oa == ob
    assert_matches_reference(vol, a, b, p, n, "chunked")


def test_empty_query(rng):
    vol = random_volume(rng)
    e, outside = vol.irradiance(np.zeros((0, 3)), np.zeros((0, 3)), return_outside=True)
    assert e.shape == (0, 3) and e.dtype == np.float32 and outside == 0


# --- shgrid query -----------------------------------------------------------------------------


@pytest.fixture
def volume_file(tmp_path, rng):
    vol = random_volume(rng)
    path = tmp_path / "vol.exr"
    vol.save(path)
    return vol, path


@pytest.mark.parametrize("suffix", [".npy", ".csv"])
def test_cli_query(suffix, volume_file, tmp_path, rng, capsys):
    vol, path = volume_file
    p, n = random_points(rng, vol, 50)
    pts = np.hstack([p, n])
    if suffix == ".npy":
        np.save(tmp_path / "pts.npy", pts)
    else:
        np.savetxt(tmp_path / "pts.csv", pts, delimiter=",", header="px,py,pz,nx,ny,nz", comments="")
    out = tmp_path / f"e{suffix}"
    assert cli.main(["query", str(path), str(tmp_path / f"pts{suffix}"), "-o", str(out), "--window", "hann"]) == 0
    assert "outside the volume, clamped" in capsys.readouterr().out
    got = np.load(out) if suffix == ".npy" else np.loadtxt(out, delimiter=",", skiprows=1)
    np.testing.assert_allclose(got, vol.irradiance(p, n, window="hann"), atol=1e-5)


@pytest.mark.parametrize("points, pattern", [
    (np.zeros((4, 5)), r"points have shape \(4, 5\) .* expected \(N, 6\)"),
    (np.array([[0, 0, 0, 0, 1, 0], [np.nan, 0, 0, 0, 1, 0.0]]), r"position at row 1 is not finite"),
    (np.array([[0, 0, 0, 0, 1, 0], [0, 0, 0, 0, 0, 0.0]]), r"normal at index 1 is zero-length"),
])
def test_cli_query_bad_points(points, pattern, volume_file, tmp_path, capsys):
    _, path = volume_file
    np.save(tmp_path / "p.npy", points)
    code = cli.main(["query", str(path), str(tmp_path / "p.npy"), "-o", str(tmp_path / "e.npy")])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert re.search(pattern, err), err
    assert not (tmp_path / "e.npy").exists()


def test_cli_query_csv_header_and_albedo(volume_file, tmp_path, capsys):
    _, path = volume_file
    (tmp_path / "p.csv").write_text("x,y,z,a,b,c\n0,0,0,0,1,0\n")
    assert cli.main(["query", str(path), str(tmp_path / "p.csv"), "-o", str(tmp_path / "e.npy")]) == 2
    assert "expected 'px,py,pz,nx,ny,nz'" in capsys.readouterr().err
    np.save(tmp_path / "p.npy", np.array([[0, 0, 0, 0, 1, 0.0]]))
    assert cli.main(["query", str(path), str(tmp_path / "p.npy"), "-o", str(tmp_path / "e.npy"),
                     "--quantity", "radiosity"]) == 2
    assert "--quantity radiosity needs --albedo R G B" in capsys.readouterr().err


def test_cli_query_choices_are_the_modules(volume_file, tmp_path, capsys):
    from shgrid.volume import LEAK_MODES, QUANTITIES, WINDOWS

    _, path = volume_file
    np.save(tmp_path / "p.npy", np.array([[0, 0, 0, 0, 1, 0.0]]))
    base = ["query", str(path), str(tmp_path / "p.npy"), "-o", str(tmp_path / "e.npy")]
    for flag, names in (("--window", WINDOWS), ("--quantity", QUANTITIES), ("--leak", LEAK_MODES)):
        assert cli.main(base + [flag, "nonsense"]) == 2
        err = capsys.readouterr().err
        assert "invalid choice: 'nonsense'" in err and all(repr(name) in err for name in names), err


# --- reordering and half records --------------------------------------------------------------


@pytest.mark.parametrize("leak", ["none", "validity", "visibility"])
@pytest.mark.parametrize("chunk", [1, 7, 1000, 5000])
def test_reordered_query_gives_the_same_bits_in_the_input_order(leak, chunk, rng, monkeypatch):
    import shgrid.volume.query as query_mod

    monkeypatch.setattr(query_mod, "BUCKET_POINTS", 4)  # small buckets: this small volume gets several
    vis = rng.uniform(0.5, 2.0, (3, 4, 5, 16, 2))
    vol = random_volume(rng, visibility=vis)
    p, n = random_points(rng, vol, 3001)
    plain, oa = vol.irradiance(p, n, leak=leak, reorder=False, return_outside=True)
    got, ob = vol.irradiance(p, n, leak=leak, chunk=chunk, return_outside=True)
    assert oa == ob > 0
    np.testing.assert_array_equal(got, plain)
    # the visit really is out of order: the first chunk's points sorted by bucket
    if chunk >= 1000:
        order = query_mod.query_order(vol, p[:chunk])
        assert not np.array_equal(order, np.arange(len(order)))


@pytest.mark.parametrize("dims, count", [((5, 4, 3), 3000), ((65, 9, 2), 20000), ((1, 1, 1), 10), ((2, 1, 7), 500)])
def test_visiting_order_matches_the_mirror(dims, count, rng):
    from shgrid.reference.query import visiting_order
    from shgrid.volume.query import bucket_layout, query_order

    vol = random_volume(rng, dims=dims)
    p, _ = random_points(rng, vol, count, margin=0.5)
    p[3] = np.nan  # a bad point still gets a bucket
    edge, bdims = bucket_layout(vol.grid, count)
    order = query_order(vol, p)
    np.testing.assert_array_equal(order, visiting_order(vol.grid, p, edge, bdims))
    np.testing.assert_array_equal(np.sort(order), np.arange(count))


def test_kept_reordering_arrays_give_the_same_bits(rng):
    # The reordering's arrays outlive a call, for the next of the same size (shgrid.volume.query.take_scratch):
    # reused, by the same volume or another of the same bucket count, and taken while another query holds
    # the idle set, they give the bits of the query without reordering.
    import shgrid.volume.query as query_mod
    from shgrid.volume.options import QueryOptions

    vol, other = random_volume(rng), random_volume(rng)
    p, n = random_points(rng, vol, 4000)
    q, m = random_points(rng, other, 4000)
    plain, other_plain = vol.irradiance(p, n, reorder=False), other.irradiance(q, m, reorder=False)
    for _ in range(2):
        np.testing.assert_array_equal(vol.irradiance(p, n, chunk=1500), plain)
        np.testing.assert_array_equal(other.irradiance(q, m, chunk=1500), other_plain)
    held = query_mod.KernelQuery(vol, QueryOptions().resolve(vol), True, 1500)  # holds the idle set
    np.testing.assert_array_equal(vol.irradiance(p, n, chunk=1500), plain)
    out = np.empty((1500, 3), np.float32)
    held(p[:1500], n[:1500], out)
    np.testing.assert_array_equal(out, plain[:1500])
    # release_scratch lets the idle set go (what the next call then makes anew gives the same bits)
    del held
    assert query_mod.release_scratch() > 0 and query_mod.release_scratch() == 0
    np.testing.assert_array_equal(vol.irradiance(p, n, chunk=1500), plain)


def test_bucket_layout_keeps_buckets_full():
    from shgrid.core.grid import Grid
    from shgrid.volume.query import BUCKET_POINTS, bucket_layout

    g = Grid((0, 0, 0), (1, 1, 1), (65, 65, 65))
    for count in (10, 10**4, 10**6, 10**8):
        edge, dims = bucket_layout(g, count)
        assert all(d == -(-64 // edge) for d in dims)
        assert np.prod(dims) * BUCKET_POINTS <= count or edge >= 64


# float16 records: each stored value rounded to nearest, relative error at most u = 2**-11
# (coefficients here are far above float16's normal minimum). E = Σ_k y_k Σ_c ŵ_c L_ck with
# ŵ = w/Σw: rounded coefficients move E by at most u Σ_k |y_k| max_c |L_ck|; rounded validities
# (w_c (1 + ε_c), |ε_c| <= u) move each ŵ_c by at most 2u/(1 - u) ŵ_c, another 2u/(1 - u) times the
# same sum. So |ΔE| <= 3.01 u Σ_k |y_k| M_k, M_k the largest |L_k| of any probe (docs/queries.md).
HALF_U = 2.0 ** -11


@pytest.mark.parametrize("leak", ["none", "validity"])
def test_half_records_within_the_half_precision_bound(leak, rng):
    vol = random_volume(rng, dims=(6, 5, 4))
    # validities that float16 rounds (0.3 is not a float16)
    v = np.where(vol.validity > 0, rng.choice([1.0, 0.3, 0.7], vol.validity.shape), 0.0)
    from shgrid.volume import ProbeVolume

    vol = ProbeVolume(vol.coeffs, vol.grid.bounds_min, vol.grid.bounds_max, validity=v)
    p, n = random_points(rng, vol, 4000)
    half = vol.irradiance(p, n, leak=leak, half=True)
    # the kernel against the mirror of the same rounding: the float32 tolerance
    mirror = vol.irradiance(p, n, leak=leak, half=True, reference=True)
    assert_matches_reference(vol, half, mirror, p, n, f"half {leak}")
    # against float64 with unrounded records: the bound above, plus the float32 tolerance
    exact = vol.irradiance(p, n, leak=leak, reference=True)
    un = n / np.linalg.norm(n, axis=1, keepdims=True)
    y = np.abs(sh.basis(un) * sh.A_HAT)                          # (N, 9)
    big = np.abs(vol.coeffs).reshape(-1, 9, 3).max(axis=0)       # (9, 3)
    bound = 3.01 * HALF_U * (y @ big) + ATOL_QUERY + RTOL_QUERY * np.abs(exact)
    err = np.abs(half - exact)
    assert (err <= bound).all(), f"worst {np.max(err / bound):.3f} of the bound"
    assert np.abs(half - exact).max() > 0  # the rounding is real
    np.testing.assert_array_equal(vol.irradiance(p, n, leak=leak, half=True, reorder=False), half)


def test_half_records_refuse_what_float16_cannot_hold(rng):
    from shgrid.volume import ProbeVolume

    c = np.zeros((2, 2, 2, 9, 3))
    c[0, 0, 0, 0, 0] = 1e5
    vol = ProbeVolume(c, (0, 0, 0), (1, 1, 1))
    with pytest.raises(ShgridError, match=r"magnitude 100000 exceeds float16's 65504; query without --half"):
        vol.irradiance(np.zeros((1, 3)), np.ones((1, 3)), half=True)
    with pytest.raises(ShgridError, match=r"exceeds float16's 65504"):
        vol.irradiance(np.zeros((1, 3)), np.ones((1, 3)), half=True, reference=True)
    with pytest.raises(ShgridError, match=r"half must be True or False"):
        QueryOptions(half="yes")


# --- chunks, out= and memory-mapped input -----------------------------------------------------


@pytest.mark.parametrize("chunk", [1, 3, 64, 1000, 10**6])
@pytest.mark.parametrize("count", [0, 1, 777])
def test_chunked_query_into_out_equals_one_call(chunk, count, rng, tmp_path):
    vol = random_volume(rng)
    p, n = random_points(rng, vol, count)
    whole, ow = vol.irradiance(p, n, chunk=10**7, reorder=False, return_outside=True)
    np.save(tmp_path / "p.npy", p.astype(np.float32))
    np.save(tmp_path / "n.npy", n)
    pm = np.load(tmp_path / "p.npy", mmap_mode="r")
    nm = np.load(tmp_path / "n.npy", mmap_mode="r")
    out = np.lib.format.open_memmap(tmp_path / "e.npy", mode="w+", dtype=np.float32, shape=(count, 3))
    got, og = vol.irradiance(pm, nm, chunk=chunk, out=out, progress=True, return_outside=True)
    assert got is out and og == ow
    out.flush()
    np.testing.assert_array_equal(np.load(tmp_path / "e.npy"), vol.irradiance(p.astype(np.float32), n))
    np.testing.assert_array_equal(got, vol.irradiance(p.astype(np.float32), n, reorder=False))
    # per-point albedo follows its chunk
    rho = rng.uniform(0, 1, (count, 3))
    np.testing.assert_array_equal(vol.irradiance(p, n, quantity="radiosity", albedo=rho, chunk=chunk),
                                  vol.irradiance(p, n, quantity="radiosity", albedo=rho))


def test_chunked_errors_name_the_row_of_the_whole_input(rng):
    vol = random_volume(rng)
    p, n = random_points(rng, vol, 50)
    p[37, 2] = np.inf
    with pytest.raises(ShgridError, match=r"position at row 37 is not finite .* in rows 35\.\.39"):
        vol.irradiance(p, n, chunk=5)
    p[37, 2] = 0
    n[41] = 0
    with pytest.raises(ShgridError, match=r"normal at index 41 is zero-length"):
        vol.irradiance(p, n, chunk=5)
    with pytest.raises(ShgridError, match=r"normal at index 41 is zero-length"):
        vol.irradiance(p, n, chunk=5, reference=True)
    with pytest.raises(ShgridError, match=r"out must be a writeable \(50, 3\) float32 array"):
        vol.irradiance(p, n, out=np.empty((50, 3)))
    with pytest.raises(ShgridError, match=r"chunk must be a whole number of points >= 1"):
        vol.irradiance(p, n, chunk=0)


def test_points_that_come_in_runs_are_not_sorted(rng, monkeypatch):
    import shgrid.volume.query as query_mod
    from shgrid.reference.query import visiting_order

    monkeypatch.setattr(query_mod, "BUCKET_POINTS", 4)
    vol = random_volume(rng, dims=(9, 9, 9))
    p, n = random_points(rng, vol, 20000)
    k = query_mod.KernelQuery(vol, QueryOptions(leak="validity").resolve(vol), True, len(p))
    walk = p[visiting_order(vol.grid, p, k.edge, k.bucket_dims)]  # bucket by bucket: long runs
    for points, runs in ((p, False), (walk, True), (p[:2], False), (walk[:2], True)):
        assert k.in_runs(points) is runs
        np.testing.assert_array_equal(vol.irradiance(points, n[:len(points)]),
                                      vol.irradiance(points, n[:len(points)], reorder=False))


@pytest.mark.parametrize("leak", ["none", "validity", "visibility"])
@pytest.mark.parametrize("half", [False, True])
def test_portable_kernel_matches_the_reference(leak, half, rng, monkeypatch):
    # kernels/query.cl's portable OpenCL C (what devices without AVX-512 compile) against the
    # float64 mirror and against the AVX-512 path this machine takes, reordered and not, with a
    # partial last block and bad points counted the same.
    import shgrid.volume.query as query_mod

    vis = rng.uniform(0.5, 2.0, (3, 4, 5, 16, 2))
    vol = random_volume(rng, visibility=vis)
    p, n = random_points(rng, vol, 3001)
    p[5], n[9] = np.nan, 0.0
    ok = np.isfinite(p).all(axis=1) & (np.abs(n).sum(axis=1) > 0)
    kw = dict(leak=leak, half=half, return_outside=True)
    fast, fo = vol.irradiance(p[ok], n[ok], **kw)
    monkeypatch.setattr(query_mod, "QUERY_PORTABLE", True)
    assert query_mod.query_defines(half)["QUERY_PORTABLE"] == 1
    slow, so = vol.irradiance(p[ok], n[ok], **kw)
    plain, po = vol.irradiance(p[ok], n[ok], reorder=False, **kw)
    mirror, _ = vol.irradiance(p[ok], n[ok], reference=True, **kw)
    assert fo == so == po > 0
    np.testing.assert_array_equal(slow, plain)
    assert_matches_reference(vol, slow, fast, p[ok], n[ok], f"portable vs AVX-512, {leak}")
    if not half:
        assert_matches_reference(vol, slow, mirror, p[ok], n[ok], f"portable {leak}")
    with pytest.raises(ShgridError, match="position at row 5 is not finite"):
        vol.irradiance(p, n, leak=leak, half=half)


def test_volumes_past_32_bit_gather_offsets_take_the_portable_path(rng, monkeypatch):
    # kernels/query.cl's AVX-512 gathers take 32-bit float offsets: a volume whose records (32 floats
    # a probe), 8 x 8 visibility maps (128 floats) or offsets pass 2^31 floats is built portable
    # (size_t offsets), which test_portable_kernel_matches_the_reference checks on small volumes.
    import shgrid.volume.query as query_mod

    assert not query_mod.wide_offsets((1 << 31) // 128 - 1, 128) and query_mod.wide_offsets((1 << 31) // 128, 128)
    assert query_mod.wide_offsets(256 ** 3, 128)                  # 256³ probes with visibility maps
    assert not query_mod.wide_offsets(256 ** 3, 2) and query_mod.wide_offsets((1 << 31) // 32, 2)
    assert query_mod.query_defines(wide=True)["QUERY_PORTABLE"] == 1 == 1 - query_mod.query_defines()["QUERY_PORTABLE"]
    # a small volume taken as wide builds the portable kernel and gives its bits
    vol = random_volume(rng, visibility=rng.uniform(0.5, 2.0, (3, 4, 5, 16, 2)))
    p, n = random_points(rng, vol, 2000)
    monkeypatch.setattr(query_mod, "QUERY_PORTABLE", True)
    portable = vol.irradiance(p, n, leak="visibility")
    monkeypatch.setattr(query_mod, "QUERY_PORTABLE", False)
    monkeypatch.setattr(query_mod, "wide_offsets", lambda probes, vis_floats: True)
    built, kernel = [], query_mod.cl.kernel
    monkeypatch.setattr(query_mod.cl, "kernel", lambda f, name, defines: built.append((name, defines)) or kernel(f, name, defines))
    np.testing.assert_array_equal(vol.irradiance(p, n, leak="visibility"), portable)
    assert [d["QUERY_PORTABLE"] for name, d in built if name == "query"] == [1]
