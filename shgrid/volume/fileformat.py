"""The probe volume file (CONVENTIONS §6): one scanline OpenEXR image, or ``.npz`` with the same names.

The image is nx wide and ny·nz tall (slice k is rows k·ny … k·ny + ny − 1, row j within it), with
27 SH channels (``L00.R`` … ``L22.B``), ``validity.V``, optionally the same 27 under ``indirect.``
and the ``visibility.`` maps (``m000``/``q000`` …: mean and mean-square distance per octahedral
texel, float32 even in half files), the ``relocation.`` offsets (``relocation.X``/``.Y``/``.Z``: metres
from each probe's grid position to where it was baked, float32 even in half files), and the header attributes ``shgrid_version``,
``shgrid_dims``, ``shgrid_min``, ``shgrid_max``, ``shgrid_sh_order``, ``shgrid_basis``,
``shgrid_meta`` (JSON) and, with visibility, ``shgrid_visibility_size``. ``.npz`` holds the arrays
``coeffs``, ``validity``, ``indirect``, ``visibility``, ``relocation`` (nz, ny, nx, 3) and the same
header names.

:func:`write_volume` writes a volume atomically; :func:`read_volume` reads and checks one and
returns its arrays (``ProbeVolume.save`` and ``ProbeVolume.load`` call them).
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..core import sh
from ..core.errors import ShgridError
from ..core.fileio import NPZ_ERRORS, atomic_output, load_array
from ..core.grid import Grid
from ..io import exr
from .arrays import INDIRECT, RELOCATION, VISIBILITY

VOLUME_VERSION = 1
BASIS = "rh2001-real-nocs"
VALIDITY_CHANNEL = "validity.V"
SH_CHANNELS = tuple(f"{name.replace('-', 'm')}.{c}" for name in sh.SH_NAMES for c in "RGB")
EXR_MAGIC = b"\x76\x2f\x31\x01"
RELOCATION_CHANNELS = tuple(f"{RELOCATION}.{a}" for a in "XYZ")


class VolumeArrays(NamedTuple):
    """What a volume file holds, checked: grid, coefficients (nz, ny, nx, 9, 3), validity (nz, ny, nx),
    indirect (or None), metadata, visibility (nz, ny, nx, O·O, 2) (or None), relocation (nz, ny, nx, 3)
    (or None)."""

    grid: Grid
    coeffs: np.ndarray
    validity: np.ndarray
    indirect: np.ndarray | None
    meta: dict
    visibility: np.ndarray | None
    relocation: np.ndarray | None = None


def header_values(grid: Grid, meta: dict) -> dict:
    """The header attributes of a volume over ``grid`` with metadata ``meta`` (without visibility)."""
    return {
        "shgrid_version": VOLUME_VERSION,
        "shgrid_dims": np.array(grid.dims, np.int32),
        "shgrid_min": np.array(grid.bounds_min, np.float32),
        "shgrid_max": np.array(grid.bounds_max, np.float32),
        "shgrid_sh_order": sh.SH_ORDER,
        "shgrid_basis": BASIS,
        "shgrid_meta": json.dumps(meta, sort_keys=True),
    }


def write_volume(path, volume, half: bool = False) -> None:
    """Write ``volume`` (a ProbeVolume) atomically: ``.exr`` (half floats with ``half``) or ``.npz``."""
    path = os.fspath(path)
    suffix = Path(path).suffix.lower()
    if suffix == ".exr":
        _write_exr(path, volume, half)
    elif suffix == ".npz":
        arrays = {"coeffs": volume.coeffs, "validity": volume.validity}
        if volume.indirect is not None:
            arrays["indirect"] = volume.indirect
        if volume.visibility is not None:
            arrays["visibility"] = volume.visibility
        if volume.relocation is not None:
            arrays["relocation"] = volume.relocation
        header = {k: np.asarray(v) for k, v in header_values(volume.grid, volume.meta).items()}
        size = sum(a.nbytes + 256 for a in (*arrays.values(), *header.values()))  # members and their headers
        with atomic_output(path, size) as tmp, open(tmp, "wb") as f:
            np.savez(f, **arrays, **header)
    else:
        raise ShgridError(f"{path}: a volume is saved as .exr or .npz, not {suffix or 'no suffix'!r}")


def _write_exr(path, volume, half):
    nz, ny, nx = volume.grid.shape
    dtype = np.float16 if half else np.float32
    channels = {}
    layers = [("", volume.coeffs)] + ([(INDIRECT + ".", volume.indirect)] if volume.indirect is not None else [])
    for prefix, c in layers:
        rows = c.reshape(nz * ny, nx, 27)
        for i, name in enumerate(SH_CHANNELS):
            channels[prefix + name] = rows[..., i].astype(dtype)
    channels[VALIDITY_CHANNEL] = volume.validity.reshape(nz * ny, nx).astype(dtype)
    header = header_values(volume.grid, volume.meta)
    if volume.visibility is not None:
        texels = volume.visibility.shape[-2]
        rows = volume.visibility.reshape(nz * ny, nx, texels, 2)
        for t in range(texels):  # distances are metres: float32 even in half files
            channels[f"{VISIBILITY}.m{t:03d}"] = rows[:, :, t, 0]
            channels[f"{VISIBILITY}.q{t:03d}"] = rows[:, :, t, 1]
        header["shgrid_visibility_size"] = math.isqrt(texels)
    if volume.relocation is not None:  # metres: float32 even in half files
        rows = volume.relocation.reshape(nz * ny, nx, 3)
        for a, name in enumerate(RELOCATION_CHANNELS):
            channels[name] = rows[..., a]
    exr.write_channels(path, channels, header)


def read_volume(path) -> VolumeArrays:
    """Read a volume from ``.exr`` or ``.npz``; damaged or inconsistent files are refused in one line."""
    path = os.fspath(path)
    suffix = Path(path).suffix.lower()
    try:
        with open(path, "rb") as f:
            magic = f.read(4)
    except FileNotFoundError:
        raise ShgridError(f"{path}: no such file; check the path") from None
    except OSError as e:
        raise ShgridError(f"{path}: cannot read the file ({e.strerror or e})") from None
    # The content decides (a renamed file still loads); the suffix breaks ties for damaged ones.
    if magic == EXR_MAGIC or (suffix == ".exr" and magic[:2] != b"PK"):
        return _read_exr(path)
    if magic[:2] == b"PK" or suffix == ".npz":
        return _read_npz(path)
    raise ShgridError(f"{path}: not a probe volume (neither OpenEXR nor .npz); give a file written by "
                      "shgrid bake or ProbeVolume.save")


def _parse_header(get, path):
    def need(key):
        value = get(key)
        if value is None:
            raise ShgridError(f"{path}: header attribute {key} is missing; not a shgrid volume "
                              "(write one with shgrid bake or ProbeVolume.save)")
        return plain(key, value)

    def plain(key, value):
        # A damaged type name makes the bindings hand back an opaque object (whose repr can fail).
        if not isinstance(value, (str, int, float, list, tuple, np.ndarray, np.generic)):
            raise ShgridError(f"{path}: header attribute {key} has an unexpected type; the file is damaged")
        return value

    try:
        version = int(np.asarray(need("shgrid_version")).reshape(()))
    except (TypeError, ValueError):
        raise ShgridError(f"{path}: shgrid_version is not an integer; the file is damaged") from None
    if version < 1 or version > VOLUME_VERSION:
        raise ShgridError(f"{path}: volume version {version} is not supported (this shgrid reads "
                          f"1 to {VOLUME_VERSION}); upgrade shgrid")
    try:
        basis = str(np.asarray(need("shgrid_basis")).reshape(()))
        order = int(np.asarray(need("shgrid_sh_order")).reshape(()))
    except (TypeError, ValueError):
        raise ShgridError(f"{path}: shgrid_basis/shgrid_sh_order are not a string and an integer; "
                          "the file is damaged") from None
    if basis != BASIS or order != sh.SH_ORDER:
        raise ShgridError(f"{path}: SH basis {basis!r} order {order} is not shgrid's "
                          f"{BASIS!r} order {sh.SH_ORDER}; convert it first")
    try:
        dims = tuple(int(d) for d in np.asarray(need("shgrid_dims")).reshape(-1))
        lo = np.asarray(need("shgrid_min"), dtype=np.float64).reshape(-1)
        hi = np.asarray(need("shgrid_max"), dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ShgridError(f"{path}: shgrid_dims/min/max are not vectors of 3; the file is damaged") from None
    if len(dims) != 3 or lo.shape != (3,) or hi.shape != (3,):
        raise ShgridError(f"{path}: shgrid_dims/min/max are not vectors of 3; the file is damaged")
    raw = get("shgrid_meta")
    try:
        meta = json.loads(str(np.asarray(plain("shgrid_meta", raw)).reshape(()))) if raw is not None else {}
        if not isinstance(meta, dict):
            raise ValueError("not an object")
    except (ValueError, RecursionError) as e:
        raise ShgridError(f"{path}: shgrid_meta is not a JSON object ({e}); the file is damaged") from None
    try:
        grid = Grid(tuple(lo), tuple(hi), dims)
    except ShgridError as e:
        raise ShgridError(f"{path}: {e}") from None
    return grid, meta


def _read_exr(path) -> VolumeArrays:
    channels, header = exr.read_channels(path)
    grid, meta = _parse_header(header.get, path)
    nz, ny, nx = grid.shape
    width = next(iter(channels.values())).shape[1] if channels else 0
    height = next(iter(channels.values())).shape[0] if channels else 0
    if (height, width) != (nz * ny, nx):
        raise ShgridError(f"{path}: image is {width}x{height} but dims {grid.dims} need {nx}x{ny * nz} "
                          "(nx wide, ny*nz tall); the file is damaged")

    def stack(prefix):
        missing = [prefix + c for c in SH_CHANNELS if prefix + c not in channels]
        if missing:
            return None, missing
        planes = np.stack([channels[prefix + c].astype(np.float32) for c in SH_CHANNELS], axis=-1)
        return planes.reshape(nz, ny, nx, 9, 3), []

    coeffs, missing = stack("")
    if missing:
        raise ShgridError(f"{path}: {len(missing)} SH channel(s) missing ({', '.join(missing[:4])}"
                          f"{', ...' if len(missing) > 4 else ''}); not a complete shgrid volume")
    indirect, missing_ind = stack(INDIRECT + ".")
    if missing_ind and len(missing_ind) < len(SH_CHANNELS):
        raise ShgridError(f"{path}: indirect layer incomplete ({', '.join(missing_ind[:4])} missing)")
    if VALIDITY_CHANNEL not in channels:
        raise ShgridError(f"{path}: channel {VALIDITY_CHANNEL} is missing; not a complete shgrid volume")
    validity = channels[VALIDITY_CHANNEL].astype(np.float32).reshape(nz, ny, nx)
    visibility = None
    vsize = header.get("shgrid_visibility_size")
    if vsize is not None:
        try:
            texels = int(np.asarray(vsize).reshape(())) ** 2
        except (TypeError, ValueError):
            raise ShgridError(f"{path}: shgrid_visibility_size is not an integer; the file is damaged") from None
        if not 1 <= texels <= len(channels):  # before naming them: a damaged size could be 10^12 names
            raise ShgridError(f"{path}: shgrid_visibility_size {vsize} does not match the file's "
                              f"{len(channels)} channels; the file is damaged")
        names = [f"{VISIBILITY}.{q}{t:03d}" for t in range(texels) for q in "mq"]
        missing = [n for n in names if n not in channels]
        if missing or texels < 1:
            raise ShgridError(f"{path}: visibility layer incomplete ({', '.join(missing[:3]) or 'size 0'} missing)")
        visibility = np.stack([channels[n].astype(np.float32) for n in names], axis=-1)
        visibility = visibility.reshape(nz, ny, nx, texels, 2)
    relocation = None
    present = [n for n in RELOCATION_CHANNELS if n in channels]
    if present:
        if len(present) < 3:
            raise ShgridError(f"{path}: relocation layer incomplete "
                              f"({', '.join(n for n in RELOCATION_CHANNELS if n not in channels)} missing)")
        relocation = np.stack([channels[n].astype(np.float32) for n in RELOCATION_CHANNELS], axis=-1)
        relocation = relocation.reshape(nz, ny, nx, 3)
    return _checked(path, VolumeArrays(grid, coeffs, validity, indirect, meta, visibility, relocation))


def _read_npz(path) -> VolumeArrays:
    load_array(path, key="coeffs", what="volume")  # validates the file with a clear message
    with np.load(path, allow_pickle=False) as d:
        def get(key):
            try:  # members are read (and their CRC checked) only here
                return d[key] if key in d.files else None
            except NPZ_ERRORS as e:
                raise ShgridError(f"{path}: array {key} cannot be read ({' '.join(str(e).split())[:120]}); "
                                  "the file is damaged, save the volume again") from None

        grid, meta = _parse_header(get, path)
        coeffs = get("coeffs")
        validity = get("validity")
        indirect = get("indirect")
        visibility = get("visibility")
        relocation = get("relocation")
    shape = grid.shape
    if coeffs is None or coeffs.shape != shape + (9, 3):
        raise ShgridError(f"{path}: coeffs have shape {None if coeffs is None else coeffs.shape}, "
                          f"dims {grid.dims} need {shape + (9, 3)}")
    if validity is None or validity.shape != shape:
        raise ShgridError(f"{path}: validity has shape {None if validity is None else validity.shape}, "
                          f"dims {grid.dims} need {shape}")
    if indirect is not None and indirect.shape != shape + (9, 3):
        raise ShgridError(f"{path}: indirect has shape {indirect.shape}, need {shape + (9, 3)}")
    if relocation is not None and relocation.shape != shape + (3,):
        raise ShgridError(f"{path}: relocation has shape {relocation.shape}, need {shape + (3,)}")
    return _checked(path, VolumeArrays(grid, coeffs, validity, indirect, meta, visibility, relocation))


def _checked(path, arrays: VolumeArrays) -> VolumeArrays:
    for name, arr in (("coefficients", arrays.coeffs), ("validity", arrays.validity),
                      ("indirect", arrays.indirect), ("visibility", arrays.visibility),
                      ("relocation", arrays.relocation)):
        if arr is not None and not np.isfinite(arr).all():
            bad = int(np.count_nonzero(~np.isfinite(arr)))
            raise ShgridError(f"{path}: {bad} non-finite {name} value(s); the file is damaged, bake it again")
    return arrays
