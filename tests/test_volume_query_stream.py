"""Streamed queries (shgrid/volume/query_stream.py): files read a chunk at a time and written as they
come give exactly the in-memory result; bad input in one line; atomic output; bounded memory."""

import os
import re
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from shgrid import cli
from shgrid.core.errors import ShgridError
from shgrid.volume import QueryOptions
from shgrid.volume.query_stream import query_file

from conftest import random_points, random_volume

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture
def volume_file(tmp_path, rng):
    vol = random_volume(rng)
    path = tmp_path / "vol.npz"
    vol.save(path)
    return vol, path


def write_csv(path, pts, blank_every=0):
    lines = ["px,py,pz,nx,ny,nz"]
    for k, row in enumerate(pts):
        lines.append(",".join(repr(float(v)) for v in row))
        if blank_every and k % blank_every == 0:
            lines.append("")
    path.write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize("count", [0, 1, 1001])
@pytest.mark.parametrize("chunk", [1, 64, 333, 10**6])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_npy_stream_equals_the_in_memory_query(count, chunk, dtype, rng, tmp_path):
    vol = random_volume(rng)
    p, n = random_points(rng, vol, count)
    pts = np.hstack([p, n]).astype(dtype)
    np.save(tmp_path / "p.npy", pts)
    got_count, outside = query_file(vol, tmp_path / "p.npy", tmp_path / "e.npy", chunk=chunk)
    want, want_outside = vol.irradiance(pts[:, :3], pts[:, 3:], return_outside=True)
    got = np.load(tmp_path / "e.npy")
    assert got.dtype == np.float32 and got.shape == (count, 3)
    assert (got_count, outside) == (count, want_outside)
    np.testing.assert_array_equal(got, want)
    # the header written ahead is np.save's: the same file bytes
    np.save(tmp_path / "want.npy", want)
    assert (tmp_path / "e.npy").read_bytes() == (tmp_path / "want.npy").read_bytes()


@pytest.mark.parametrize("chunk", [1, 5, 64, 10**6])
@pytest.mark.parametrize("suffix", [".npy", ".csv"])
def test_csv_stream_in_chunks(chunk, suffix, rng, tmp_path):
    vol = random_volume(rng)
    p, n = random_points(rng, vol, 203)
    pts = np.hstack([p, n])
    write_csv(tmp_path / "p.csv", pts, blank_every=17)
    opts = QueryOptions(quantity="radiosity", albedo=(0.5, 0.25, 1.0), window="hann")
    count, _ = query_file(vol, tmp_path / "p.csv", tmp_path / f"e{suffix}", opts, chunk=chunk)
    assert count == len(pts)
    want = vol.irradiance(p, n, options=opts)
    if suffix == ".npy":
        np.testing.assert_array_equal(np.load(tmp_path / "e.npy"), want)
    else:
        text = (tmp_path / "e.csv").read_text()
        assert text.splitlines()[0] == "r,g,b"
        # %.9g round-trips float32
        np.testing.assert_array_equal(np.loadtxt(tmp_path / "e.csv", delimiter=",", skiprows=1,
                                                 ndmin=2).astype(np.float32), want)


def test_npz_points_and_reference(rng, tmp_path):
    vol = random_volume(rng)
    p, n = random_points(rng, vol, 100)
    np.savez(tmp_path / "p.npz", points=np.hstack([p, n]))
    query_file(vol, tmp_path / "p.npz", tmp_path / "e.npy", chunk=30, reference=True)
    np.testing.assert_array_equal(np.load(tmp_path / "e.npy"), vol.irradiance(p, n, reference=True).astype(np.float32))


def test_fortran_order_npy(rng, tmp_path):
    vol = random_volume(rng)
    p, n = random_points(rng, vol, 100)
    np.save(tmp_path / "p.npy", np.asfortranarray(np.hstack([p, n])))
    query_file(vol, tmp_path / "p.npy", tmp_path / "e.npy", chunk=7)
    np.testing.assert_array_equal(np.load(tmp_path / "e.npy"), vol.irradiance(p, n))


def test_cli_query_streams_with_half_and_without_reordering(volume_file, rng, tmp_path, capsys):
    vol, path = volume_file
    p, n = random_points(rng, vol, 500)
    np.save(tmp_path / "p.npy", np.hstack([p, n]))
    base = ["query", str(path), str(tmp_path / "p.npy"), "--chunk", "77"]
    assert cli.main(base + ["-o", str(tmp_path / "a.npy")]) == 0
    assert "at 500 points" in capsys.readouterr().out
    assert cli.main(base + ["-o", str(tmp_path / "b.npy"), "--no-reorder"]) == 0
    assert cli.main(base + ["-o", str(tmp_path / "h.npy"), "--half"]) == 0
    a, b, h = (np.load(tmp_path / f"{k}.npy") for k in "abh")
    np.testing.assert_array_equal(a, vol.irradiance(p, n))
    np.testing.assert_array_equal(b, a)
    np.testing.assert_array_equal(h, vol.irradiance(p, n, half=True))
    assert cli.main(base + ["-o", str(tmp_path / "c.npy"), "--chunk", "0"]) == 2
    assert "--chunk must be at least 1" in capsys.readouterr().err


def truncated(tmp_path):
    np.save(tmp_path / "t.npy", np.zeros((100, 6)))
    data = (tmp_path / "t.npy").read_bytes()
    (tmp_path / "t.npy").write_bytes(data[:-50])
    return "t.npy"


@pytest.mark.parametrize("make, pattern", [
    (lambda d: np.save(d / "s.npy", np.zeros((4, 5))) or "s.npy", r"s\.npy: points have shape \(4, 5\) .* expected \(N, 6\)"),
    (lambda d: np.save(d / "u.npy", np.array([["a"] * 6])) or "u.npy", r"u\.npy: points have shape \(1, 6\) and dtype <U1"),
    (truncated, r"t\.npy: truncated: \d+ bytes, its header promises 4928"),
    (lambda d: (d / "g.npy").write_bytes(b"not numpy") and "g.npy", r"g\.npy: not a readable NumPy \.npy file"),
    (lambda d: (d / "b.csv").write_text("px,py,pz,nx,ny,nz\n1,1,1,1,1\n") and "b.csv",
     r"b\.csv: not a table of numbers: line 2, '1,1,1,1,1', is not 6 numbers"),
])
def test_bad_points_are_refused_in_one_line(make, pattern, volume_file, tmp_path, capsys):
    _, path = volume_file
    name = make(tmp_path)
    code = cli.main(["query", str(path), str(tmp_path / name), "-o", str(tmp_path / "e.npy")])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert re.search(pattern, err), err
    assert not (tmp_path / "e.npy").exists()


def test_csv_bad_row_in_a_later_chunk_names_its_line(volume_file, rng, tmp_path, capsys):
    _, path = volume_file
    pts = np.ones((40, 6))
    write_csv(tmp_path / "p.csv", pts, blank_every=10)  # blank lines after rows 0, 10, 20, 30
    lines = (tmp_path / "p.csv").read_text().splitlines()
    lines[30] = "1,1,nan?,1,1,1"
    (tmp_path / "p.csv").write_text("\n".join(lines) + "\n")
    code = cli.main(["query", str(path), str(tmp_path / "p.csv"), "-o", str(tmp_path / "e.csv"), "--chunk", "4"])
    err = capsys.readouterr().err
    assert code == 2 and "line 31, '1,1,nan?,1,1,1', is not 6 numbers" in err, err


def test_bad_row_in_a_later_chunk_keeps_the_previous_output(volume_file, rng, tmp_path, capsys):
    vol, path = volume_file
    p, n = random_points(rng, vol, 100)
    p[73, 0] = np.nan
    np.save(tmp_path / "p.npy", np.hstack([p, n]))
    (tmp_path / "e.npy").write_bytes(b"previous")
    code = cli.main(["query", str(path), str(tmp_path / "p.npy"), "-o", str(tmp_path / "e.npy"), "--force",
                     "--chunk", "10"])
    err = capsys.readouterr().err
    assert code == 2 and "p.npy: position at row 73 is not finite" in err, err
    assert (tmp_path / "e.npy").read_bytes() == b"previous"
    assert sorted(os.listdir(tmp_path)) == ["e.npy", "p.npy", "vol.npz"]


def test_interrupted_query_leaves_no_partial_file(rng, tmp_path, monkeypatch):
    import shgrid.volume.query as query_mod

    vol = random_volume(rng)
    p, n = random_points(rng, vol, 100)
    np.save(tmp_path / "p.npy", np.hstack([p, n]))
    (tmp_path / "e.npy").write_bytes(b"previous")
    real, calls = query_mod.KernelQuery.__call__, []

    def interrupted(self, *a):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(self, *a)

    monkeypatch.setattr(query_mod.KernelQuery, "__call__", interrupted)
    with pytest.raises(KeyboardInterrupt):
        query_file(vol, tmp_path / "p.npy", tmp_path / "e.npy", chunk=10)
    assert (tmp_path / "e.npy").read_bytes() == b"previous"
    assert sorted(os.listdir(tmp_path)) == ["e.npy", "p.npy"]


def test_stream_errors(rng, tmp_path):
    vol = random_volume(rng)
    np.save(tmp_path / "p.npy", np.zeros((3, 6)))
    with pytest.raises(ShgridError, match=r"unknown output type '\.json'"):
        query_file(vol, tmp_path / "p.npy", tmp_path / "e.json")
    with pytest.raises(ShgridError, match=r"one albedo \(R, G, B\) for all points"):
        query_file(vol, tmp_path / "p.npy", tmp_path / "e.npy",
                   QueryOptions(quantity="radiosity", albedo=np.ones((3, 3))))
    with pytest.raises(ShgridError, match=r"chunk must be a whole number"):
        query_file(vol, tmp_path / "p.npy", tmp_path / "e.npy", chunk=0)
    with pytest.raises(ShgridError, match=r"q\.npy: no such file"):
        query_file(vol, tmp_path / "q.npy", tmp_path / "e.npy")


@pytest.mark.skipif(not os.path.exists("/proc/self/clear_refs"), reason="needs Linux's /proc peak-RSS reset")
def test_memory_stays_bounded_by_the_chunk(tmp_path):
    """3 million points (72 MB of float32 points in, 36 MB out) in chunks of 200 000: the process's
    peak resident memory grows by far less than the arrays (a memory check, not a timing)."""
    count, chunk = 3_000_000, 200_000
    pts = np.lib.format.open_memmap(tmp_path / "p.npy", mode="w+", dtype=np.float32, shape=(count, 6))
    rng = np.random.default_rng(5)
    for start in range(0, count, chunk):
        block = rng.uniform(-1.0, 3.0, (chunk, 6)).astype(np.float32)
        block[:, 3:] += 0.1
        pts[start:start + chunk] = block
    pts.flush()
    del pts
    # /proc/self/status's VmHWM is this process's own peak (getrusage's ru_maxrss keeps the parent's
    # across fork and exec); clear_refs 5 resets it to the resident size now.
    script = textwrap.dedent(f"""
        import numpy as np

        def status(field):
            with open("/proc/self/status") as f:
                return next(int(line.split()[1]) * 1024 for line in f if line.startswith(field + ":"))

        from shgrid.volume.query_stream import query_file
        from shgrid.volume import ProbeVolume
        rng = np.random.default_rng(0)
        c = rng.standard_normal((8, 8, 8, 9, 3)); c[..., 0, :] += 5
        vol = ProbeVolume(c, (0, 0, 0), (2, 2, 2))
        np.save({str(tmp_path / 'w.npy')!r}, np.ones((10, 6), np.float32))
        query_file(vol, {str(tmp_path / 'w.npy')!r}, {str(tmp_path / 'we.npy')!r}, chunk={chunk})  # kernels built
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        before = status("VmRSS")
        n, _ = query_file(vol, {str(tmp_path / 'p.npy')!r}, {str(tmp_path / 'e.npy')!r}, chunk={chunk})
        print(n, status("VmHWM") - before)
    """)
    env = {**os.environ, "PYTHONPATH": ROOT + os.pathsep + os.environ.get("PYTHONPATH", "")}
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=600)
    assert done.returncode == 0, done.stderr
    n, growth = map(int, done.stdout.split())
    assert n == count
    arrays = count * 6 * 4 + count * 3 * 4
    assert 0 < growth < arrays / 4, f"peak RSS grew {growth / 1e6:.0f} MB for {arrays / 1e6:.0f} MB of arrays"
    out = np.load(tmp_path / "e.npy", mmap_mode="r")
    assert out.shape == (count, 3) and np.isfinite(out[-chunk:]).all()
