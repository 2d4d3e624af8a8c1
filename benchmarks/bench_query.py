"""Query throughput: ProbeVolume.irradiance on 10 million points of a 64³ volume, end to end.

Measured side by side in one run, best of --repeat, each row the whole API call (validation,
reordering, kernel, results back in the input's order) on float32 arrays in memory:

- three point sets: random (uniform in the box), sorted (the same points sorted by probe cell,
  as a renderer's tiles might give them) and mesh vertices (a UV sphere over the volume whose
  vertices come in the mesh's row order: neighbours in the list are neighbours in space);
- each with and without reordering (a counting sort of each chunk by probe bucket on the device,
  kernels/query.cl) and with half-float probe records (``half=True``);
- ratios to the float64 NumPy reference (``reference=True``, timed on the first --ref-points
  random points and compared per point; target ≥ 100× for random points) and to the in-cache
  rate: the same query on random points of an 8³ volume, whose probe records (64 KB) stay in
  cache (target ≥ 0.6 for random points).

Then (--streamed N, off by default: it writes about 36 N bytes to a temporary folder) ``shgrid query``
from an N-point .npy to an .npy, timed with its peak resident memory (target for N = 10⁸: under
1 GB); and the leak-control and direct-light modes side by side on a baked level
(scenes/two_rooms.toml, its 16 x 6 x 8 grid, face size 16), --scene-points random points in its
rooms: plain (leak none), validity, visibility (Chebyshev test of the distance maps), trace (8
segments traced per point) and exact direct light (64 emitter/sky samples plus one shadow ray per light).

Usage: python benchmarks/bench_query.py [--points 10000000] [--dims 64] [--repeat 3] [--scene-points 1000000]
       [--streamed 100000000]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from common import best_time, print_machine

from shgrid.volume import ProbeVolume

TARGET_REFERENCE = 100
TARGET_IN_CACHE = 0.6


def sphere_vertices(n: int, d: int) -> tuple[np.ndarray, np.ndarray]:
    """The vertices of a UV sphere of about n vertices filling a d³ box, in the mesh's row order,
    with their normals."""
    k = int(np.sqrt(n)) + 1
    theta, phi = np.meshgrid(np.linspace(0.01, np.pi - 0.01, k), np.linspace(0, 2 * np.pi, k, endpoint=False),
                             indexing="ij")
    nor = np.stack([np.sin(theta) * np.cos(phi), np.cos(theta), np.sin(theta) * np.sin(phi)], -1).reshape(-1, 3)[:n]
    centre, radius = (d - 1) / 2, 0.45 * (d - 1)
    return (centre + radius * nor).astype(np.float32), nor.astype(np.float32)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=10_000_000)
    ap.add_argument("--dims", type=int, default=64)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--ref-points", type=int, default=300_000)
    ap.add_argument("--scene-points", type=int, default=1_000_000)
    ap.add_argument("--streamed", type=int, default=0, metavar="N",
                    help="also time shgrid query on N points from .npy to .npy, with its peak memory")
    args = ap.parse_args()

    rng = np.random.default_rng(0)
    d = args.dims
    coeffs = rng.standard_normal((d, d, d, 9, 3)).astype(np.float32)
    coeffs[..., 0, :] += 5.0
    validity = np.where(rng.random((d, d, d)) < 0.05, 0.0, 1.0).astype(np.float32)  # 5 % invalid
    vol = ProbeVolume(coeffs, (0, 0, 0), (d - 1.0, d - 1.0, d - 1.0), validity=validity)
    n = args.points
    pos = rng.uniform(-0.5, d - 0.5, (n, 3)).astype(np.float32)
    nor = rng.standard_normal((n, 3)).astype(np.float32)
    cell = np.clip(pos, 0, d - 1.001).astype(np.int64)
    by_cell = np.argsort(cell[:, 0] + d * (cell[:, 1] + d * cell[:, 2]), kind="stable")
    mesh_pos, mesh_nor = sphere_vertices(n, d)
    small = ProbeVolume(coeffs[:8, :8, :8], (0, 0, 0), (7.0, 7.0, 7.0), validity=validity[:8, :8, :8])
    small_pos = rng.uniform(-0.5, 7.5, (n, 3)).astype(np.float32)
    out = np.empty((n, 3), np.float32)

    print_machine()
    print(f"volume {d}^3 probes ({vol.records().nbytes / 1e6:.0f} MB of probe records, "
          f"{vol.records(half=True).nbytes / 1e6:.0f} MB half), {n:,} points, end to end")

    t_cache = best_time(lambda: small.irradiance(small_pos, nor, out=out, reorder=False), args.repeat)
    m = min(args.ref_points, n)
    t_ref = best_time(lambda: vol.irradiance(pos[:m], nor[:m], reference=True), 1) * (n / m)
    sets = [("random", pos, nor), ("sorted", pos[by_cell], nor[by_cell]), ("mesh vertices", mesh_pos, mesh_nor)]
    rows = []
    for name, p, q in sets:
        for label, kw in (("", dict(reorder=False)), ("reordered", dict()), ("reordered, half", dict(half=True)),
                          ("half", dict(reorder=False, half=True))):
            t = best_time(lambda: vol.irradiance(p, q, out=out, **kw), args.repeat)
            rows.append((f"{name}{', ' + label if label else ''}", t))
    print(f"{'points':32} {'Mpoints/s':>10} {'vs reference':>13} {'vs in cache':>12}")
    for name, t in rows:
        print(f"{name:32} {n / t / 1e6:>10.2f} {t_ref / t:>12.0f}x {t_cache / t:>12.2f}")
    print(f"{'in cache (8^3 volume)':32} {n / t_cache / 1e6:>10.2f} {t_ref / t_cache:>12.0f}x {1:>12.2f}")
    print(f"{'reference':32} {n / t_ref / 1e6:>10.3f}   (float64 NumPy, timed on {m:,} random points)")
    t_best = min(t for name, t in rows if name.startswith("random, reordered"))
    print(f"query: random points reordered, {t_ref / t_best:.0f}x the reference (target >= {TARGET_REFERENCE}), "
          f"{t_cache / t_best:.2f} of the in-cache rate (target >= {TARGET_IN_CACHE})")
    if args.streamed:
        streamed(vol, args.streamed)
    if args.scene_points:
        modes(args)


def streamed(vol, count: int, chunk: int = 1 << 20):
    """shgrid query on ``count`` points from .npy to .npy in a child process: wall time, peak RSS."""
    rng = np.random.default_rng(2)
    d = vol.grid.dims[0]
    with tempfile.TemporaryDirectory(prefix="bench_query_") as tmp:
        vol_path, pts_path, out_path = (os.path.join(tmp, f) for f in ("vol.npz", "points.npy", "e.npy"))
        vol.save(vol_path)
        pts = np.lib.format.open_memmap(pts_path, mode="w+", dtype=np.float32, shape=(count, 6))
        for start in range(0, count, chunk):
            m = min(chunk, count - start)
            pts[start:start + m, :3] = rng.uniform(-0.5, d - 0.5, (m, 3))
            pts[start:start + m, 3:] = rng.standard_normal((m, 3))
        pts.flush()
        del pts
        # The child reports its own peak (VmHWM; getrusage's ru_maxrss keeps this parent's across fork and exec).
        script = ("import sys; from shgrid import cli; code = cli.main(sys.argv[1:]); "
                  "print(next(l for l in open('/proc/self/status') if l.startswith('VmHWM:')).split()[1]); "
                  "sys.exit(code)")
        t = time.perf_counter()
        done = subprocess.run([sys.executable, "-c", script, "query", vol_path, pts_path, "-o", out_path],
                              capture_output=True, text=True)
        wall = time.perf_counter() - t
        if done.returncode:
            raise SystemExit(done.stderr)
        peak = int(done.stdout.split()[-1]) * 1024
        size = os.path.getsize(pts_path) + os.path.getsize(out_path)
        print(f"\nstreamed: shgrid query {count:,} points .npy -> .npy ({size / 1e9:.1f} GB of files): "
              f"{wall:.1f} s wall ({count / wall / 1e6:.2f} Mpoints/s, volume load included), "
              f"peak RSS {peak / 1e6:.0f} MB (target < 1000 MB)")


def modes(args):
    from shgrid.bake import BakeSettings, bake
    from shgrid.scene import load_scene

    here = os.path.dirname(os.path.abspath(__file__))
    scene = load_scene(os.path.join(here, "..", "scenes", "two_rooms.toml"))
    vol, _ = bake(scene, BakeSettings.from_scene(scene, face_size=16))
    rng = np.random.default_rng(1)
    n = args.scene_points
    pos = np.stack([rng.uniform(-3.9, 3.9, n), rng.uniform(0.1, 2.4, n), rng.uniform(-1.9, 1.9, n)], 1).astype(np.float32)
    nor = rng.standard_normal((n, 3)).astype(np.float32)
    print(f"\nleak control and direct light on two_rooms ({vol.grid.dims} probes, {scene.triangle_count} triangles), "
          f"{n:,} points")
    print(f"{'mode':28} {'Mpoints/s':>10} {'vs plain':>9}")
    rows = [("plain (leak none)", dict(leak="none")), ("validity", dict(leak="validity")),
            ("visibility", dict(leak="visibility")), ("trace", dict(leak="trace", scene=scene)),
            ("direct exact + visibility", dict(leak="visibility", scene=scene, direct="exact")),
            ("direct exact + trace", dict(leak="trace", scene=scene, direct="exact"))]
    base = None
    for name, kw in rows:
        m = n if "direct" not in kw else max(1, n // 10)  # exact direct: ~70 rays a point
        t = best_time(lambda: vol.irradiance(pos[:m], nor[:m], **kw), 1)
        rate = m / t
        base = base or rate
        print(f"{name:28} {rate / 1e6:>10.3f} {rate / base:>9.3f}")

if __name__ == "__main__":
    main()
