"""Bake a probe volume for a scene: capture, direct light, bounces, validity (CONVENTIONS §5–7).

The data's way:

0. **Relocation** (``relocate.py``), with ``relocate`` on: probes inside geometry or against a
   surface are moved within their cell to where they see the fewest back faces; every later
   step works at the moved positions, and the offsets become the volume's ``relocation`` layer.
1. **Capture** (``capture.py``, ``kernels/capture.cl``), once, in bricks of probes: every probe
   sees the sky, emitters and the direct light reflected at its hits, and through each hit's
   final-gather ray (one of its cosine samples, traced on to its hit y, where the direct light is
   sampled again) the second reflection; the texel maps are projected onto SH at once and each
   ray's gather hit is kept for the bounces.
2. **Delta lights at the probe** (``capture.py``): point, spot and directional lights, added
   analytically with a shadow ray.
3. **Bounces** (``bounce.py``, ``kernels/bounce.cl``): each re-uses the gather hits and reads the
   previous bounce's *indirect* volume (light reflected by surfaces only) there, two reflections
   past the probe, so nothing is counted twice and the volume's own interpolation error reaches
   the probes attenuated by two albedos (a final gather as in Jensen 1996, "Global illumination
   using photon maps", with the volume in the photon map's place; DDGI reads it at the first hit).

``bounces`` counts surface reflections between an emitter (light, emissive surface, sky) and the
probe: 0 = probes see only emitters and the sky, 1 = direct lighting, b = b − 1 inter-reflections.
The capture gives reflections 1 and 2, each bounce pass two more (a fixed odd count starts from
reflection 1 alone: 3 = 1 + 2 + the volume of 1 read at the gather hits); ``"auto"`` iterates
until the volume changes by less than ``tolerance`` (0.1 %).

Every random number is a function of (seed, probe, ray, sample): the same inputs give a
bit-identical volume, whatever the brick size or the runner (``runners.py``).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from .. import __version__
from ..core.errors import OutOfSpaceError, ShgridWarning
from ..volume.record import probe_records
from ..volume.volume import ProbeVolume
from .bounce import capture_reflections
from .capture import RAY_DTYPE, delta_lights_at_probes
from .context import bake_context
from .cubemaps import wanted_probes, write_cubemaps
from .estimate import check_size
from .lock import bake_lock
from .runners import DaskRunner, LocalRunner
from ..scene.bake_settings import BakeSettings
from .options import RunOptions
from .store import Store


@dataclass
class BakeReport:
    """What a bake did: counts and timings, recorded in the volume's metadata."""

    probes: int = 0
    invalid_probes: int = 0
    relocated_probes: int = 0       # probes moved off their grid point before the capture (relocate.py)
    bounces: int = 0
    converged: bool = True
    changes: list = field(default_factory=list)
    rays: int = 0                   # primary rays of the capture
    front_hits: int = 0             # primary rays that hit a front face (each sends shadow rays)
    shadow_rays_per_hit: int = 0    # lights + 2 x light samples (emitters, cosine/sky), when lit
    gather_hits: int = 0            # final-gather rays that hit a front face
    rays_per_gather_hit: int = 0    # lights + 2 x light samples + 8 probe-visibility rays
    noise: dict = field(default_factory=dict)
    seconds: dict = field(default_factory=dict)

    @property
    def traced_rays(self) -> int:
        """Every ray the capture traced: primary, shadow, light-sampling, gather and visibility rays."""
        return (self.rays + self.front_hits * self.shadow_rays_per_hit
                + self.gather_hits * self.rays_per_gather_hit)


def noise_estimate(halves, indirect, validity) -> dict:
    """The bake's estimated noise: per valid probe, half the spread of its two half-sample
    estimates of the reflected light (``halves`` (N, 2, 9, 3): the texel maps' checkerboard halves,
    ``capture.project_halves``), over the L2 norm of the reflected light's 27 coefficients; the
    median and 90th percentile over probes, and the spread over the total, ``of_total`` (Σ noise /
    Σ norm). Angular detail finer than two texels counts too, so this is an upper estimate."""
    ok = validity.reshape(-1) > 0
    if not ok.any() or not halves.size:
        return {"median": 0.0, "p90": 0.0, "of_total": 0.0}
    spread = 0.5 * np.linalg.norm((halves[:, 0] - halves[:, 1]).reshape(len(halves), -1), axis=1)[ok]
    norm = np.linalg.norm(indirect.reshape(len(indirect), -1), axis=1)[ok]
    rel = spread / np.maximum(norm, 1e-30)
    rel = rel[norm > 0] if (norm > 0).any() else np.zeros(1)
    return {"median": float(np.median(rel)), "p90": float(np.percentile(rel, 90)),
            "of_total": float(spread.sum() / max(norm.sum(), 1e-30))}


def warn_if_nothing_emits(scene, lighting) -> bool:
    """One :class:`ShgridWarning` naming the scene file when no light, emissive triangle or sky
    gives light (the volume would be all zero); True when it warned."""
    lit = any(np.any(np.asarray(light.intensity) > 0) for light in scene.lights)
    if lit or lighting.n_emissive > 0 or not lighting.sky_black:
        return False
    if os.path.splitext(scene.path)[1].lower() in (".gltf", ".glb"):
        how = (f"add a light or an emissive material in the glTF, or give it a sky: wrap it in a TOML scene "
               f'("# right-handed, y-up, metres", then [[object]] mesh = "{os.path.basename(scene.path)}" '
               "and [sky] radiance = [1, 1, 1]) and bake that")
    else:
        how = 'add a [[light]], a material with emission, or [sky] radiance = [1, 1, 1]'
    warnings.warn(f"{scene.path}: nothing emits light (no light, no emissive surface, a black sky): the volume "
                  f"will be black; {how}", ShgridWarning, stacklevel=3)
    return True


def bake(scene, settings: BakeSettings | None = None, options: RunOptions | None = None):
    """Bake a probe volume for ``scene`` over ``scene.grid``.

    Parameters
    ----------
    scene : shgrid.scene.Scene
    settings : BakeSettings, optional
        Default: the scene's ``[bake]`` table (:meth:`BakeSettings.from_scene`).
    options : RunOptions, optional
        Bricks, saved cube maps, progress bars, checkpoint and resume, Dask, reproducible
        metadata (default: one process, a temporary checkpoint, no bars).

    Returns
    -------
    volume : ProbeVolume
        Total radiance per probe (coefficients (nz, ny, nx, 9, 3)), validity (0 where the
        back-face fraction exceeds the threshold), the ``indirect`` layer (light reflected by
        surfaces only), the ``visibility`` layer (distance maps), the ``relocation`` layer (each
        probe's offset from its grid point; with ``relocate`` on) and metadata (settings, scene
        name and content hash, timings, bounces).
    report : BakeReport

    Raises
    ------
    ShgridError
        Options that do not work together, a missing cube-map folder, a bake too big for the
        memory or the disk, another bake's checkpoint, a checkpoint another bake is writing
        (its lock, ``CHECKPOINT.lock``, names the process and host).
    OutOfSpaceError
        A brick or the manifest had no room on the disk (a full disk, a quota, a file-size limit):
        one line naming the file and the bytes it needed. The finished bricks of a ``checkpoint``
        are kept, and ``resume=True`` continues once there is room.

    Warns
    -----
    ShgridWarning
        Nothing in the scene emits light: the volume will be black. A resumed checkpoint's brick
        is damaged (baked again) or its lock was stale (taken over).
    """
    s = settings if settings is not None else BakeSettings.from_scene(scene)
    run = options or RunOptions()
    run.check()
    # One bake per checkpoint (lock.py); a temporary one is this bake's alone.
    with bake_lock(run.checkpoint) if run.checkpoint is not None else contextlib.nullcontext():
        return _bake(scene, s, run)


def _bake(scene, s: BakeSettings, run: RunOptions):
    t_start = time.perf_counter()
    temporary = run.checkpoint is None
    store_dir = tempfile.mkdtemp(prefix="shgrid-bake-") if temporary else run.checkpoint
    try:
        est = check_size(scene, s, run.brick_probes, store_dir)
    except BaseException:
        if temporary:
            os.rmdir(store_dir)
        raise
    brick = est["brick"]
    count = scene.grid.count
    bricks = [(b0, min(b0 + brick, count)) for b0 in range(0, count, brick)]
    ctx = bake_context(scene, s)
    warn_if_nothing_emits(scene, ctx.lighting)
    wanted = wanted_probes(scene.grid, run.save_cubemaps, run.cubemap_probes)
    report = BakeReport(probes=count)
    report.seconds["bvh"] = ctx.bvh_seconds
    report.seconds["relocate"] = ctx.relocate_seconds
    relocation = None if ctx.offsets is None else ctx.offsets.reshape(scene.grid.shape + (3,))
    report.relocated_probes = 0 if ctx.offsets is None else int((ctx.offsets != 0).any(axis=1).sum())
    if run.dask:
        if temporary:
            os.rmdir(store_dir)
        runner = DaskRunner(run.dask, scene, s, wanted)
    else:
        manifest = {"shgrid": __version__, "scene_hash": scene.content_hash, "records": str(RAY_DTYPE),
                    "settings": {**s.meta(), "brick_probes": run.brick_probes},
                    "grid": scene.grid.to_dict(), "brick": brick}
        runner = LocalRunner(scene, s, Store(store_dir, manifest, run.resume, temporary), run.progress, wanted)

    finished = False
    try:
        t0 = time.perf_counter()
        direct = s.bounces == "auto" or s.bounces >= 1
        caps = runner.capture(bricks, direct)

        def cat(key):
            return np.concatenate([c[key] for c in caps])

        const_total, r1, r2, backface = cat("total"), cat("indirect"), cat("second"), cat("backface")
        halves1, halves2 = cat("halves"), cat("halves_second")
        visibility = cat("visibility") if s.visibility_size else None
        capture_maps = {p: m for c in caps for p, m in c["maps"].items()}
        deltas = delta_lights_at_probes(scene, ctx.lighting.tracer, ctx.positions)
        report.seconds["capture"] = time.perf_counter() - t0
        report.rays = count * ctx.rays_per_probe
        report.front_hits = sum(c["front_hits"] for c in caps)
        report.gather_hits = sum(c["gather_hits"] for c in caps)
        lighting = ctx.lighting
        ls = s.light_samples if lighting.n_emissive else 0
        sky = s.light_samples if lighting.n_emissive or not lighting.sky_black else 0
        if direct:
            # Per lit hit: one per light, the emitter and cosine samples (one of them the gather ray,
            # traced even with nothing to sample); per gather hit: the same and 8 probe-visibility rays.
            report.shadow_rays_per_hit = len(scene.lights) + ls + max(sky, 1)
            report.rays_per_gather_hit = len(scene.lights) + ls + sky + 8

        validity = (backface <= s.backface_threshold).astype(np.float32)
        report.invalid_probes = int((validity == 0).sum())
        shape = scene.grid.shape
        lo, hi = scene.grid.bounds_min, scene.grid.bounds_max
        vis = None if visibility is None else visibility.reshape(shape + visibility.shape[1:])

        def volume(coeffs, ind, meta=None):
            return ProbeVolume(coeffs.reshape(shape + (9, 3)), lo, hi, validity.reshape(shape),
                               indirect=ind.reshape(shape + (9, 3)), meta=meta, visibility=vis,
                               relocation=relocation)

        # The first two reflections are exact (capture: r1 at the probe rays' hits, r2 through the
        # final-gather rays); each bounce gathers the volume of reflections 1..m at the gather hits,
        # which gives reflections 3..m + 2. A fixed odd count starts from reflection 1 alone.
        seen = const_total - r1 + deltas             # emitters and sky seen from the probe
        target = s.max_bounces if s.bounces == "auto" else s.bounces
        if not direct:
            bounces, indirect, halves = 0, np.zeros_like(r1), np.zeros_like(halves1)
        elif capture_reflections(target) == 1:
            bounces, indirect, halves = 1, r1, halves1
        else:
            bounces, indirect, halves = 2, r1 + r2, halves1 + halves2
        total = seen + indirect
        maps = dict(capture_maps)
        t0 = time.perf_counter()
        while direct and bounces < target:
            prev = volume(indirect, indirect)  # light from surfaces only
            results = runner.bounce(len(report.changes) + 1, bricks, probe_records(prev.coeffs, prev.validity),
                                    prev.nearest_valid)
            g = np.concatenate([r[0] for r in results])
            if wanted:
                maps = {p: capture_maps[p] + m for r in results for p, m in r[1].items()}
            new_indirect = r1 + r2 + g[:, 0]
            change = float(np.abs(seen + new_indirect - total).max() / max(np.abs(seen + new_indirect).max(), 1e-30))
            report.changes.append(change)
            indirect, halves = new_indirect, halves1 + halves2 + g[:, 1:]
            total = seen + indirect
            bounces += 2
            if s.bounces == "auto" and change < s.tolerance:
                break
        if wanted and bounces >= 2:
            second_maps = {p: m for c in caps for p, m in c["maps_second"].items()}
            maps = {p: m + second_maps[p] for p, m in maps.items()}
        report.converged = not (s.bounces == "auto" and report.changes and report.changes[-1] >= s.tolerance)
        report.bounces = bounces
        report.noise = noise_estimate(halves, indirect, validity)
        report.seconds["bounces"] = time.perf_counter() - t0
        if wanted:
            write_cubemaps(run.save_cubemaps, s.face_size, scene.grid, maps)
        finished = True
    except OutOfSpaceError as e:
        if temporary:
            raise
        raise e.with_then(f"resume the bake (its finished bricks are kept in {store_dir})") from None
    finally:
        runner.close(keep=run.keep_checkpoint if finished else True)
    report.seconds["total"] = time.perf_counter() - t_start

    meta = {
        "shgrid": __version__,
        "scene": scene.name,
        "scene_hash": scene.content_hash,
        "settings": s.meta(),
        "bounces_reached": report.bounces,
        "converged": report.converged,
        "last_change": report.changes[-1] if report.changes else 0.0,
        "invalid_probes": report.invalid_probes,
        "relocated_probes": report.relocated_probes,
        "rays": report.rays,
        "traced_rays": report.traced_rays,
        "noise": report.noise,
    }
    if not run.reproducible:
        meta["seconds"] = {k: round(v, 3) for k, v in report.seconds.items()}
    return volume(total, indirect, meta), report
