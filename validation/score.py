"""Score a baked probe volume against converged path-traced irradiance (``mitsuba_truth.py``).

::

    python validation/score.py VOLUME.exr truth.npz            # the bake's figures
    python validation/score.py VOLUME.exr truth.npz --ideal    # ... and the reference figures
    python validation/score.py truth.npz --ideal --save-ideal ideal.exr

The volume is queried exactly as an engine would: ``shgrid.ProbeVolume.load(VOLUME).irradiance(
positions, normals)`` with its defaults (trilinear, invalid probes left out, the default normal
offset of a tenth of the smallest probe spacing; ``--normal-offset`` overrides it).

Figures (per query point i, with luminance Y = 0.2126 R + 0.7152 G + 0.0722 B):

- ``median`` and ``p90``: the median and 90th percentile over the points of the relative error of
  luminance |Y_vol,i − Y_true,i| / Y_true,i. These are the figures of issue 4's targets.
- ``mean R/G/B``: the mean over the points of each channel's relative error |E_vol − E_true| / E_true.
- ``bias``: the median of Y_vol / Y_true − 1 (signed: negative = the volume is too dark).
- ``noise``: the median relative standard error of the truth itself (it adds to the errors above;
  at 1 % it moves a 7 % median by well under 0.1 %).

With ``--ideal`` two reference figures are added, both from Mitsuba's own converged radiance:

- ``ideal grid``: a volume over the scene's grid (or ``--dims``/``--spacing``) whose probes' order-2
  coefficients are projected (:func:`shgrid.projection.project`) from Mitsuba cube maps at the probes (face
  size ``--face-size``, ``--texel-spp`` jittered paths per texel, delta lights added as
  E⊥·Y_lm(l)), validity 0 where the back-face fraction exceeds ``--backface-threshold``, queried
  like the bake's volume. What a perfect bake of this grid would score.
- ``per-point order 2``: the same projection at each query point itself, E from its own 9
  coefficients: the error of order-2 SH alone, without interpolation between probes.

Where the error is (a second table, and ``breakdown`` in ``--json``), for the volume given:

- ``near surfaces`` / ``free space``: the points within ``--near`` (default half the smallest
  probe spacing) of a triangle, and the others (exact point-to-triangle distance, brute force);
- ``direct part`` / ``indirect part``: |ΔE| of each part over the point's whole E. The truth's
  direct part is shgrid's own exact direct light at the point (lights, emitters and sky with
  shadow rays, ``direct="exact"`` with :data:`SPLIT_SAMPLES` samples), its indirect part Mitsuba's E
  minus that; the volume's indirect part is its ``indirect.`` layer (queried like the volume),
  its direct part its E minus that. Needs the scene (``--scene`` or the truth's) and the layer;
- ``order-2 floor`` (with ``--ideal``): the per-point order-2 probes' error over the same
  points, and what share of the bake's median and p90 it is: what no probe grid can remove.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.dirname(HERE))

from shgrid.core.errors import ShgridError
from shgrid.core.grid import Grid

LUMA = np.array([0.2126, 0.7152, 0.0722])
SPLIT_SAMPLES = 1024  # emitter and sky samples per point of the truth's direct part (breakdown)
TINY = 1e-12  # W/m²: a truth this dark cannot carry a relative error; such points are left out


def load_truth(path: str) -> dict:
    try:
        with np.load(path) as z:
            t = {k: z[k] for k in z.files}
    except (OSError, ValueError) as e:
        raise ShgridError(f"{path}: cannot read a truth file ({e}); make one with validation/mitsuba_truth.py") from None
    for key in ("positions", "normals", "E", "stderr", "settings"):
        if key not in t:
            raise ShgridError(f"{path}: no array {key!r}; make the file with validation/mitsuba_truth.py")
    t["settings"] = json.loads(str(t["settings"]))
    return t


def errors(e_est, truth: dict) -> dict:
    """The figures of one estimate (N, 3) against a truth."""
    e_true = np.asarray(truth["E"], np.float64)
    e_est = np.asarray(e_est, np.float64)
    y_true, y_est = e_true @ LUMA, e_est @ LUMA
    ok = y_true > TINY
    rel = np.abs(y_est[ok] - y_true[ok]) / y_true[ok]
    with np.errstate(divide="ignore", invalid="ignore"):
        ch = np.abs(e_est - e_true) / e_true
    ch = np.where(e_true > TINY, ch, np.nan)[ok]
    se_y = np.sqrt((np.asarray(truth["stderr"]) ** 2) @ LUMA ** 2)[ok] / y_true[ok]
    return {
        "points": int(ok.sum()), "left_out": int((~ok).sum()),
        "median": float(np.median(rel)), "p90": float(np.percentile(rel, 90)),
        "mean": float(rel.mean()), "max": float(rel.max()),
        "mean_rgb": [float(x) for x in np.nanmean(ch, axis=0)],
        "bias": float(np.median(y_est[ok] / y_true[ok] - 1.0)),
        "noise": float(np.median(se_y)),
    }


def subset(truth: dict, keep) -> dict:
    """The truth at the points ``keep`` (bool (N,)), for :func:`errors`."""
    return {**truth, **{k: np.asarray(truth[k])[keep] for k in ("positions", "normals", "E", "stderr")}}


def point_triangle_distance(points, triangles, chunk: int = 1 << 20) -> np.ndarray:
    """Exact distance (N,) from each point (N, 3) to the nearest of the triangles (T, 3, 3), brute force."""
    p = np.asarray(points, np.float64)
    tri = np.asarray(triangles, np.float64).reshape(-1, 3, 3)
    out = np.full(len(p), np.inf)
    if not len(tri):
        return out

    def seg(q, a, b):   # (n, t) distance from q (n, 1, 3) to segments a..b (1, t, 3)
        ab = b - a
        t = np.clip(np.einsum("ntk,ntk->nt", q - a, np.broadcast_to(ab, (len(q),) + ab.shape[1:])) /
                    np.maximum(np.einsum("ntk,ntk->nt", ab, ab), 1e-300), 0.0, 1.0)
        return np.linalg.norm(q - (a + t[..., None] * ab), axis=-1)

    a, b, c = tri[None, :, 0], tri[None, :, 1], tri[None, :, 2]
    n = np.cross(b - a, c - a)
    area2 = np.linalg.norm(n, axis=-1)
    unit = n / np.maximum(area2, 1e-300)[..., None]
    step = max(1, chunk // len(tri))
    for s in range(0, len(p), step):
        q = p[s:s + step, None, :]
        h = np.einsum("ntk,ntk->nt", q - a, np.broadcast_to(unit, (len(q),) + unit.shape[1:]))
        foot = q - h[..., None] * unit
        # Inside when the foot is on the inner side of every edge (same sign as the normal).
        inside = area2 > 0
        for u, v in ((a, b), (b, c), (c, a)):
            inside = inside & (np.einsum("ntk,ntk->nt", np.cross(v - u, foot - u), np.broadcast_to(n, foot.shape)) >= 0)
        d = np.where(inside, np.abs(h), np.inf)
        d = np.minimum(d, np.minimum(seg(q, a, b), np.minimum(seg(q, b, c), seg(q, c, a))))
        out[s:s + step] = d.min(axis=1)
    return out


def exact_direct(scene, truth: dict) -> np.ndarray:
    """shgrid's exact direct irradiance (N, 3) at the truth's points: lights, emitters and sky."""
    import shgrid

    g = scene.grid
    zero = np.zeros(g.shape + (9, 3), np.float32)
    vol = shgrid.ProbeVolume(zero, g.bounds_min, g.bounds_max, indirect=zero)
    return np.asarray(vol.irradiance(truth["positions"], truth["normals"], direct="exact", scene=scene,
                                     direct_samples=SPLIT_SAMPLES, leak="validity"), np.float64)


def breakdown(vol, truth: dict, args, e_vol, scene=None, e_floor=None) -> dict:
    """Where the volume's error is: near surfaces vs free space, direct vs indirect, the order-2 floor."""
    spacing = vol.grid.spacing[vol.grid.spacing > 0]
    near_d = args.near if args.near is not None else (0.5 * float(spacing.min()) if spacing.size else 0.0)
    out = {"near_distance": near_d}
    if scene is None:
        scene = scene_for(truth, args)
    dist = point_triangle_distance(truth["positions"], scene.triangles)
    near = dist <= near_d
    parts = {"all": np.ones(len(dist), bool), "near": near, "free": ~near}
    for key, keep in parts.items():
        f = errors(e_vol[keep], subset(truth, keep)) if keep.any() else None
        if f is not None and e_floor is not None:
            fl = errors(e_floor[keep], subset(truth, keep))
            f["floor_median"], f["floor_p90"] = fl["median"], fl["p90"]
        out[key] = f
    if vol.indirect is not None:
        e_true = np.asarray(truth["E"], np.float64)
        y_true = e_true @ LUMA
        ok = y_true > TINY
        e_dir = exact_direct(scene, truth)
        qargs = argparse.Namespace(**{**vars(args), "direct": None})
        e_ind, _ = query(vol, truth, qargs, scene if args.leak == "trace" else None, layer="indirect")
        d_dir = np.abs((e_vol - e_ind - e_dir) @ LUMA)[ok] / y_true[ok]
        d_ind = np.abs((e_ind - (e_true - e_dir)) @ LUMA)[ok] / y_true[ok]
        share = float(d_dir.sum() / max(d_dir.sum() + d_ind.sum(), 1e-300))
        out["direct"] = {"points": int(ok.sum()), "median": float(np.median(d_dir)),
                         "p90": float(np.percentile(d_dir, 90)), "share": share,
                         "truth_share": float(np.median((e_dir @ LUMA)[ok] / y_true[ok]))}
        out["indirect"] = {"points": int(ok.sum()), "median": float(np.median(d_ind)),
                           "p90": float(np.percentile(d_ind, 90)), "share": 1.0 - share}
    return out


def format_breakdown(name: str, b: dict) -> list:
    """The lines of the breakdown table."""
    pct = lambda x: f"{100 * x:6.2f} %"   # noqa: E731
    lines = [f"where the error is ({name}):",
             f"  {'':36s} {'points':>6s} {'median':>8s} {'p90':>8s}"
             + ("   order-2 floor median / p90 (share of the bake's)" if b["all"] and "floor_median" in b["all"] else "")]
    d = b["near_distance"]
    for key, label in (("all", "all points"), ("near", f"near surfaces (<= {d:.3g} m)"), ("free", "free space")):
        f = b[key]
        if f is None:
            lines.append(f"  {label:36s} {0:6d}")
            continue
        row = f"  {label:36s} {f['points']:6d} {pct(f['median'])} {pct(f['p90'])}"
        if "floor_median" in f:
            row += (f"   {pct(f['floor_median'])} / {pct(f['floor_p90'])}  ({f['floor_median'] / f['median']:.0%} / "
                    f"{f['floor_p90'] / f['p90']:.0%})")
        lines.append(row)
    for key, label in (("direct", "direct part  |dE_dir| / E"), ("indirect", "indirect part |dE_ind| / E")):
        f = b.get(key)
        if f is not None:
            extra = f"   (truth's direct part: median {f['truth_share']:.0%} of E)" if key == "direct" else ""
            lines.append(f"  {label:36s} {f['points']:6d} {pct(f['median'])} {pct(f['p90'])}   "
                         f"{f['share']:.0%} of the summed error{extra}")
    return lines


def format_row(name: str, f: dict) -> str:
    r, g, b = (100 * x for x in f["mean_rgb"])
    return (f"{name:22s} median {100 * f['median']:6.2f} %   p90 {100 * f['p90']:6.2f} %   "
            f"mean R/G/B {r:5.1f} / {g:5.1f} / {b:5.1f} %   bias {100 * f['bias']:+6.2f} %   "
            f"({f['points']} points, truth noise {100 * f['noise']:.2f} %)")


def query(volume, truth: dict, args, scene=None, layer=None):
    """E of a volume at the truth's points; only the query options given on the command line are passed."""
    kw = {} if layer is None else {"layer": layer}
    if args.normal_offset is not None:
        kw["normal_offset"] = args.normal_offset
    if args.leak:
        kw["leak"] = args.leak
    if args.direct:
        kw["direct"] = args.direct
    if args.leak == "trace" or args.direct == "exact":
        kw["scene"] = scene
    e, outside = volume.irradiance(truth["positions"], truth["normals"], return_outside=True, **kw)
    return np.asarray(e, np.float64), outside


def scene_for(truth: dict, args):
    """The scene of the truth (or ``--scene``)."""
    from mitsuba_truth import resolve_scene

    from shgrid.scene import load_scene

    return load_scene(args.scene or resolve_scene(truth["settings"]["scene"]))


def scene_changed(scene, settings: dict) -> bool:
    """Whether ``scene`` is not the scene the truth was computed for: its geometry, materials,
    lights, sky or grid differ (``light_hash``; the bake settings, whose defaults change between
    versions, decide no truth). A truth without ``light_hash`` is compared whole (``content_hash``)."""
    from shgrid.scene.hashing import content_hash

    if "light_hash" in settings:
        return content_hash(scene, bake=False) != settings["light_hash"]
    return scene.content_hash != settings.get("content_hash", scene.content_hash)


def query_scene(truth: dict, args):
    """The scene for leak="trace" / direct="exact" queries (None when neither is asked for)."""
    if args.leak != "trace" and args.direct != "exact":
        return None
    return scene_for(truth, args)


def ideal_figures(truth_data: dict, args, log) -> list:
    """(name, figures) of the ideal grid and the per-point order-2 probes."""
    import mitsuba_truth as mt

    import shgrid

    settings = truth_data["settings"]
    scene_path = args.scene or mt.resolve_scene(settings["scene"])
    tr = mt.Truth(scene_path, args.variant, args.threads)
    if scene_changed(tr.scene, settings):
        log(f"warning: {scene_path} has changed since the truth was computed (content hash differs)")
    g = tr.scene.grid
    if args.dims:
        g = Grid(g.bounds_min, g.bounds_max, tuple(args.dims))
    elif args.spacing:
        g = Grid.from_spacing(g.bounds_min, g.bounds_max, args.spacing)
    rows = []
    t0 = time.time()
    log(f"ideal grid: {g.dims} = {g.count} probes, face size {args.face_size}, {args.texel_spp} paths per texel")
    coeffs, bf = tr.probe_coefficients(g.positions().reshape(-1, 3), args.face_size, args.texel_spp,
                                       args.seed, log)
    validity = (bf <= args.backface_threshold).astype(np.float32)
    meta = {"source": "validation/score.py --ideal (Mitsuba cube maps)", "scene": tr.scene.name,
            "content_hash": tr.scene.content_hash, "face_size": args.face_size, "texel_spp": args.texel_spp,
            "backface_threshold": args.backface_threshold, "seed": args.seed}
    vol = shgrid.ProbeVolume.from_probes(g, coeffs.astype(np.float32), validity, meta=meta)
    if args.save_ideal:
        vol.save(args.save_ideal)
        log(f"wrote {args.save_ideal}")
    # The ideal volume has neither a visibility layer nor an indirect layer: those queries fall back.
    qargs = argparse.Namespace(**vars(args))
    if args.leak == "visibility":
        qargs.leak = "validity"
        log("ideal grid: no visibility layer, queried with --leak validity")
    if args.direct == "exact":
        qargs.direct = None
        log("ideal grid: no indirect layer, queried with --direct volume")
    e, outside = query(vol, truth_data, qargs, query_scene(truth_data, qargs))
    f = errors(e, truth_data)
    f.update(probes=g.count, invalid_probes=int((validity == 0).sum()), seconds=round(time.time() - t0, 1),
             outside=outside)
    rows.append((f"ideal grid {'x'.join(map(str, g.dims))}", f))
    t1 = time.time()
    log(f"per-point order 2: {len(truth_data['positions'])} points")
    c_pt, _ = tr.probe_coefficients(truth_data["positions"], args.face_size, args.texel_spp, args.seed + 1, log)
    e_pt = np.asarray(shgrid.irradiance(c_pt, truth_data["normals"], reference=True), np.float64)
    f = errors(e_pt, truth_data)
    f.update(seconds=round(time.time() - t1, 1))
    rows.append(("per-point order 2", f))
    return rows, e_pt


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Score a probe volume against Mitsuba ground truth (validation/README.md).")
    ap.add_argument("files", nargs="+", metavar="FILE", help="[VOLUME.exr|.npz] TRUTH.npz")
    ap.add_argument("--normal-offset", type=float, default=None,
                    help="metres along the normal before interpolation (default: the volume's default)")
    ap.add_argument("--leak", choices=("none", "validity", "visibility", "trace"),
                    help="leak control of the queries (default: the volume's own default)")
    ap.add_argument("--direct", choices=("volume", "exact"),
                    help="direct light from the volume (default) or exact at the point (+ indirect layer)")
    ap.add_argument("--ideal", action="store_true", help="also compute the ideal-grid and per-point order-2 figures")
    ap.add_argument("--scene", help="scene of the ideal figures (default: the one named in the truth file)")
    ap.add_argument("--dims", type=int, nargs=3, metavar=("NX", "NY", "NZ"), help="ideal grid dims (default the scene's)")
    ap.add_argument("--spacing", type=float, help="ideal grid spacing in metres (default the scene's grid)")
    ap.add_argument("--face-size", type=int, default=32)
    ap.add_argument("--texel-spp", type=int, default=4, help="paths per cube-map texel (default 4)")
    ap.add_argument("--backface-threshold", type=float, default=0.25)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--save-ideal", metavar="PATH", help="write the ideal grid as a probe volume (.exr or .npz)")
    ap.add_argument("--variant", default="llvm_ad_rgb")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--near", type=float, metavar="D",
                    help="points within D metres of a surface count as near (default half the smallest spacing)")
    ap.add_argument("--no-breakdown", action="store_true", help="leave out the table of where the error is")
    ap.add_argument("--json", metavar="PATH", help="also write the figures as JSON")
    args = ap.parse_args(argv)

    def log(msg):
        print(msg, file=sys.stderr, flush=True)

    try:
        if len(args.files) > 2:
            raise ShgridError(f"give VOLUME TRUTH or TRUTH (with --ideal), got {len(args.files)} files")
        volume_path, truth_path = (args.files if len(args.files) == 2 else (None, args.files[0]))
        if volume_path is None and not args.ideal:
            raise ShgridError("no volume given: score.py VOLUME.exr truth.npz, or truth.npz --ideal")
        truth = load_truth(truth_path)
        s = truth["settings"]
        print(f"truth: {truth_path} ({s.get('scene_name')}, {len(truth['E'])} points, seed {s.get('seed')}, "
              f"min distance {s.get('min_distance', float('nan')):.3g} m)")
        rows = []
        vol = e = scene = here = None  # here: the truth's scene, loaded once
        if volume_path:
            import shgrid

            vol = shgrid.ProbeVolume.load(volume_path)
            scene = query_scene(truth, args)
            e, outside = query(vol, truth, args, scene)
            f = errors(e, truth)
            f["outside"] = outside
            rows.append((os.path.basename(volume_path), f))
            # The volume records its scene's hash with the bake settings: compared with the truth's
            # scene file as it is now, and that file with the truth (scene_changed).
            baked = vol.meta.get("scene_hash") or vol.meta.get("content_hash")
            here = scene if scene is not None else scene_for(truth, args)
            if (baked and baked != here.content_hash) or scene_changed(here, s):
                log(f"warning: {volume_path} was baked from a scene with another content hash than the truth's")
        e_floor = None
        if args.ideal:
            more, e_floor = ideal_figures(truth, args, log)
            rows += more
        for name, f in rows:
            print(format_row(name, f))
        where = None
        if vol is not None and not args.no_breakdown:
            where = breakdown(vol, truth, args, e, here, e_floor)
            print("\n".join(format_breakdown(os.path.basename(volume_path), where)))
        if args.json:
            with open(args.json, "w") as fh:
                json.dump({"truth": truth_path, "settings": s, "figures": dict(rows), "breakdown": where}, fh, indent=1)
        return 0
    except ShgridError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
