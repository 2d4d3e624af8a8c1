"""How big a bake is before it starts: bricks, memory, checkpoint and volume disk, and the refusal of bakes that do not fit."""

from __future__ import annotations

import os

from ..core.errors import ShgridError
from ..core.fileio import format_bytes, free_bytes
from ..trace.materials import needs_per_hit
from .bounce import bounce_passes
from .capture import RAY_DTYPE, RAY_SHADE_DTYPE
from .store import CAPTURE_ARRAYS
from ..scene.bake_settings import BakeSettings

BRICK_RAY_BUDGET = 1 << 22  # rays per brick (a brick's texel maps and hit records stay small)


def brick_size(scene, s: BakeSettings, brick_probes: int | None = None) -> int:
    """Probes per brick: ``brick_probes``, else as many as fit :data:`BRICK_RAY_BUDGET` rays (at least 1)."""
    rays = 6 * s.face_size**2 * s.texel_samples**2
    return brick_probes or max(1, min(scene.grid.count, BRICK_RAY_BUDGET // rays))


def estimate(scene, s: BakeSettings, brick_probes: int | None = None, half: bool = False) -> dict:
    """Bytes of memory, of checkpoint disk and of the volume file a bake needs (before allocating anything).

    Returns
    -------
    dict
        ``memory``, ``disk`` (the checkpoint: ray records, captures and every bounce pass's
        coefficients, at most ``max_bounces`` passes for ``bounces = "auto"``) and ``volume`` (the
        volume file at most: its planes uncompressed, half floats with ``half``), in bytes;
        ``probes`` (the grid's count), ``brick`` (probes per brick).
    """
    n = scene.grid.count
    rays_per_probe = 6 * s.face_size**2 * s.texel_samples**2
    brick = brick_size(scene, s, brick_probes)
    o2 = s.visibility_size**2
    per_probe = 8 * 27 * 8 + o2 * 2 * 4 + 128 + 8       # coefficient arrays, visibility, records
    ray_bytes = (RAY_SHADE_DTYPE if needs_per_hit(scene) else RAY_DTYPE).itemsize
    per_brick_ray = ray_bytes * 2 + 2 * 12 / s.texel_samples**2  # rays (+ device copy), maps
    passes = bounce_passes(s.max_bounces if s.bounces == "auto" else s.bounces)
    # A capture holds total, indirect, second and the two half-sample projections of indirect and of
    # second (7 x 27 float64), the back-face fraction and the visibility map of every probe; a bounce
    # pass its light and its two halves (3 x 27 float64). A capture .npz also carries the counts and
    # the saved maps: 6 members more, each with its zip entry and .npy header (about 250 bytes); the
    # .npy files' own headers (128 bytes) are left out.
    members = len(CAPTURE_ARRAYS) + 6
    captures = -(-n // brick)
    checkpoint = (n * rays_per_probe * ray_bytes + n * (7 * 27 * 8 + 8 + o2 * 2 * 4) + captures * members * 240
                  + passes * n * 3 * 27 * 8)
    volume = n * ((2 * 27 + 1) * (2 if half else 4) + o2 * 2 * 4) + 65536  # + header and offset tables
    return {"memory": int(n * per_probe + brick * rays_per_probe * per_brick_ray + 9 * 4 * rays_per_probe),
            "disk": int(checkpoint), "volume": int(volume), "probes": n, "brick": brick}


def available_memory() -> int:
    """Bytes of memory available to a new allocation (``MemAvailable``, else the free pages)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):  # pragma: no cover
        return 1 << 62


def _folder_bytes(folder) -> int:
    """Bytes of the files directly in ``folder`` (0 when it is not there): a checkpoint's finished bricks."""
    try:
        with os.scandir(folder) as entries:
            return sum(e.stat().st_size for e in entries if e.is_file(follow_symlinks=False))
    except OSError:
        return 0


def _existing_folder(path) -> str:
    """``path`` if it is a folder, else the folder it would be created in."""
    return path if os.path.isdir(path) else os.path.dirname(os.path.abspath(path))


def check_size(scene, s: BakeSettings, brick_probes: int | None, store_dir: str | None, output: str | None = None,
               half: bool = False) -> dict:
    """:func:`estimate`, refusing a bake that needs over 80 % of the available memory or over 90 % of
    the free disk: the checkpoint under ``store_dir`` (where the rays are kept; less what its
    finished bricks already take, for a resumed bake) and, given ``output``, the volume file, both
    counted against one file system when they share it (the checkpoint is removed only once the
    volume is written)."""
    est = estimate(scene, s, brick_probes, half)
    have = available_memory()
    if est["memory"] > 0.8 * have:
        raise ShgridError(
            f"the bake of {est['probes']:,} probes needs about {est['memory'] / 2**30:.1f} GiB of memory and "
            f"{have / 2**30:.1f} GiB are available; use fewer probes (--spacing larger, --dims smaller), "
            f"a smaller --face-size or --brick")
    needs = {}  # file system -> [(what, where, bytes)]
    if store_dir is not None:
        folder = _existing_folder(store_dir)
        kept = _folder_bytes(store_dir) if os.path.isdir(store_dir) else 0
        needs.setdefault(os.stat(folder).st_dev, []).append(("checkpoint", store_dir, max(0, est["disk"] - kept)))
    if output is not None:
        folder = _existing_folder(output)
        needs.setdefault(os.stat(folder).st_dev, []).append(("volume", output, est["volume"]))
    for parts in needs.values():
        total = sum(b for _, _, b in parts)
        free = free_bytes(_existing_folder(parts[0][1]))
        if free is None or total <= 0.9 * free:
            continue
        what = " and ".join(f"{format_bytes(b)} for the {name} {where}" for name, where, b in parts)
        raise ShgridError(
            f"the bake of {est['probes']:,} probes needs about {what}, and {format_bytes(free)} are free on that "
            "file system; free space, or use a smaller --face-size, --texel-samples or fewer probes")
    return est
