"""Bake a probe volume for a scene: capture, direct light, bounces, validity (CONVENTIONS §5–7).

The data's way:

0. **Relocation** (``relocate.py``), with ``relocate`` on: probes inside geometry or against a
   surface are moved within their cell to where they see the fewest back faces; every later
   step works at the moved positions, and the offsets become the volume's ``relocation`` layer.
1. **Capture** (``capture.py``, ``kernels/capture.cl``), once, in bricks of probes: every probe
   sees the sky, emitters and the direct light reflected at its hits; the texel maps are projected
   onto SH at once and each ray's hit is kept for the bounces.
2. **Delta lights at the probe** (``capture.py``): point, spot and directional lights, added
   analytically with a shadow ray.
3. **Bounces** (``bounce.py``, ``kernels/bounce.cl``): each re-uses the hits and gathers the
   previous bounce's *indirect* volume (light reflected by surfaces only), so nothing is counted twice.

``bounces`` counts surface reflections between an emitter (light, emissive surface, sky) and the
probe: 0 = probes see only emitters and the sky, 1 = direct lighting, b = b − 1 inter-reflections;
``"auto"`` iterates until the volume changes by less than ``tolerance`` (0.1 %).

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
from .capture import delta_lights_at_probes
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
    shadow_rays_per_hit: int = 0    # lights + 2 x light samples (emitters, cosine/sky) + 8, when lit
    seconds: dict = field(default_factory=dict)

    @property
    def traced_rays(self) -> int:
        """Every ray the capture traced: primary plus shadow and light-sampling rays."""
        return self.rays + self.front_hits * self.shadow_rays_per_hit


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
        manifest = {"shgrid": __version__, "scene_hash": scene.content_hash,
                    "settings": {**s.meta(), "brick_probes": run.brick_probes},
                    "grid": scene.grid.to_dict(), "brick": brick}
        runner = LocalRunner(scene, s, Store(store_dir, manifest, run.resume, temporary), run.progress, wanted)

    finished = False
    try:
        t0 = time.perf_counter()
        direct = s.bounces == "auto" or s.bounces >= 1
        caps = runner.capture(bricks, direct)
        const_total = np.concatenate([c["total"] for c in caps])
        const_ind = np.concatenate([c["indirect"] for c in caps])
        backface = np.concatenate([c["backface"] for c in caps])
        visibility = np.concatenate([c["visibility"] for c in caps]) if s.visibility_size else None
        capture_maps = {p: m for c in caps for p, m in c["maps"].items()}
        deltas = delta_lights_at_probes(scene, ctx.lighting.tracer, ctx.positions)
        report.seconds["capture"] = time.perf_counter() - t0
        report.rays = count * ctx.rays_per_probe
        report.front_hits = sum(c["front_hits"] for c in caps)
        lighting = ctx.lighting
        sampled = lighting.n_emissive > 0 or not lighting.sky_black
        # Per lit hit: one per light, the emitter and cosine samples, and 8 probe-visibility rays.
        report.shadow_rays_per_hit = (len(scene.lights) + (s.light_samples if lighting.n_emissive else 0)
                                      + (s.light_samples if sampled else 0) + 8) if direct else 0

        validity = (backface <= s.backface_threshold).astype(np.float32)
        report.invalid_probes = int((validity == 0).sum())
        shape = scene.grid.shape
        lo, hi = scene.grid.bounds_min, scene.grid.bounds_max
        vis = None if visibility is None else visibility.reshape(shape + visibility.shape[1:])

        def volume(coeffs, ind, meta=None):
            return ProbeVolume(coeffs.reshape(shape + (9, 3)), lo, hi, validity.reshape(shape),
                               indirect=ind.reshape(shape + (9, 3)), meta=meta, visibility=vis,
                               relocation=relocation)

        total = const_total + deltas
        indirect = const_ind if direct else np.zeros_like(const_ind)
        bounces = 0 if s.bounces == 0 else 1
        target = s.max_bounces if s.bounces == "auto" else s.bounces
        maps = dict(capture_maps)
        t0 = time.perf_counter()
        while bounces < target:
            prev = volume(indirect, indirect)  # light from surfaces only
            results = runner.bounce(bounces, bricks, probe_records(prev.coeffs, prev.validity), prev.nearest_valid)
            g = np.concatenate([r[0] for r in results])
            if wanted:
                maps = {p: capture_maps[p] + m for r in results for p, m in r[1].items()}
            new_total = const_total + deltas + g
            change = float(np.abs(new_total - total).max() / max(np.abs(new_total).max(), 1e-30))
            report.changes.append(change)
            total, indirect = new_total, const_ind + g
            bounces += 1
            if s.bounces == "auto" and change < s.tolerance:
                break
        report.converged = not (s.bounces == "auto" and report.changes and report.changes[-1] >= s.tolerance)
        report.bounces = bounces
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
    }
    if not run.reproducible:
        meta["seconds"] = {k: round(v, 3) for k, v in report.seconds.items()}
    return volume(total, indirect, meta), report
