"""The probe record: one probe's coefficients and validity as the volume-sampling kernels read them.

Defined here once; the kernels get the layout as ``-D`` options (:func:`kernel_defines`) and
``kernels/volume_sample.h`` refuses to build without them. 32 float32 (128 bytes) per probe::

    float  0 ..  7   red of coefficients 0 .. 7     (one aligned float8 load)
    float  8 .. 15   green of coefficients 0 .. 7   (float8)
    float 16 .. 23   blue of coefficients 0 .. 7    (float8)
    float 24 .. 26   red, green, blue of coefficient 8   \\  one float4 load:
    float 27         validity                             /  (R8, G8, B8, validity)
    float 28 .. 31   zero (padding to 128 bytes)

so the blend of a cell's 8 probes is 4 aligned vector loads and 4 FMAs per probe. Half records
(``half=True``, the query option ``half``) keep the layout in float16: 64 bytes a probe, one cache
line, read with ``vload_half`` (``-DVOLUME_RECORD_HALF``).
"""

from __future__ import annotations

import numpy as np

from ..core import cl
from ..core.errors import ShgridError

PROBE_RECORD = np.dtype([
    ("red", "<f4", (8,)),
    ("green", "<f4", (8,)),
    ("blue", "<f4", (8,)),
    ("last", "<f4", (3,)),      # coefficient 8, RGB
    ("validity", "<f4"),
    ("padding", "<f4", (4,)),
])
RECORD_FLOATS = PROBE_RECORD.itemsize // 4
RECORD_ALIGN = 128  # bytes: aligned float8 loads need 32; 128 keeps every record within one pair of cache lines
HALF_MAX = float(np.finfo(np.float16).max)  # 65504: larger coefficients have no half record


def _offset(field: str) -> int:
    """Offset of a field in floats."""
    return PROBE_RECORD.fields[field][1] // 4


# What the kernels' vector loads rely on: float8 runs start on 8 floats, the tail on 4, and the
# validity follows coefficient 8 inside that float4.
assert RECORD_FLOATS == 32 and RECORD_ALIGN % PROBE_RECORD.itemsize == 0
assert all(_offset(f) % 8 == 0 for f in ("red", "green", "blue")) and _offset("last") % 4 == 0
assert _offset("validity") == _offset("last") + 3


def kernel_defines(half: bool = False) -> dict[str, int]:
    """The ``-D`` constants of the record layout (``kernels/volume_sample.h`` refuses to build without
    them); ``half``: records of float16 (:func:`probe_records` with ``half``)."""
    return {**({"VOLUME_RECORD_HALF": 1} if half else {}),
        "VOLUME_RECORD": RECORD_FLOATS,
        "VOLUME_RECORD_RED": _offset("red"),
        "VOLUME_RECORD_GREEN": _offset("green"),
        "VOLUME_RECORD_BLUE": _offset("blue"),
        "VOLUME_RECORD_TAIL": _offset("last"),
    }


def probe_records(coeffs, validity, half: bool = False) -> np.ndarray:
    """Probe records of a volume's layer, shape (nprobes, 32), float32 (float16 with ``half``), 128-byte aligned.

    Parameters
    ----------
    coeffs : array_like, shape (..., 9, 3)
        Coefficients per probe, in flat probe order.
    validity : array_like, shape (...)
        Validity per probe, the same probes.
    half : bool
        Round every value to float16 (nearest): relative error at most 2**-11 each, absolute
        2**-25 below 2**-14; refused where a coefficient exceeds :data:`HALF_MAX`.

    Returns
    -------
    ndarray, shape (nprobes, 32), float32 (float16): each row one :data:`PROBE_RECORD` (its halves).
    """
    c = np.asarray(coeffs, np.float32).reshape(-1, 9, 3)
    out = cl.aligned_empty((c.shape[0], RECORD_FLOATS), np.float32, RECORD_ALIGN)
    rec = out.view(PROBE_RECORD).reshape(-1)
    rec["red"] = c[:, :8, 0]
    rec["green"] = c[:, :8, 1]
    rec["blue"] = c[:, :8, 2]
    rec["last"] = c[:, 8, :]
    rec["validity"] = np.asarray(validity, np.float32).reshape(-1)
    rec["padding"] = 0.0
    if not half:
        return out
    big = float(np.abs(out).max(initial=0.0))
    if not big <= HALF_MAX:
        raise ShgridError(f"half records: a coefficient of magnitude {big:.6g} exceeds float16's {HALF_MAX:.0f}; "
                          "query without --half (half=False)")
    halves = cl.aligned_empty(out.shape, np.float16, RECORD_ALIGN)
    halves[...] = out
    return halves
