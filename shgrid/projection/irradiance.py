"""Irradiance from SH coefficients on the OpenCL device (host side of ``kernels/irradiance.cl``)."""

from __future__ import annotations

import numpy as np

from ..core import cl, sh
from ..core.errors import ShgridError


def check_normals(normals, what: str = "normal", first: int = 0, scope: str = "in all") -> np.ndarray:
    """Refuse zero-length and non-finite normals, naming the first bad index; returns float array (..., 3).

    ``first`` is the index of the first row given (a chunk of a longer input), ``scope`` what the
    count of bad rows is over."""
    n = np.asarray(normals)
    if n.shape[-1:] != (3,):
        raise ShgridError(f"normals have shape {n.shape}, expected (..., 3)")
    if not np.issubdtype(n.dtype, np.number):
        raise ShgridError(f"normals have dtype {n.dtype}, expected floats")
    # Fast path in the array's own precision; rows it flags (zero, non-finite, or overflowing the
    # square) are checked again in float64, so a huge but finite normal is still accepted.
    work = n if n.dtype in (np.float32, np.float64) else n.astype(np.float64)
    sq = np.einsum("...k,...k->...", work, work)
    suspect = ~(sq > 0.0) | ~np.isfinite(sq)
    if not suspect.any():
        return n
    a = np.abs(n.astype(np.float64))
    bad = suspect & (~np.isfinite(a).all(axis=-1) | (a.max(axis=-1) == 0.0))
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        where = first + idx[0] if len(idx) == 1 else idx
        kind = "non-finite" if not np.isfinite(a[idx]).all() else "zero-length"
        raise ShgridError(
            f"{what} at index {where} is {kind} ({', '.join(repr(float(v)) for v in n[idx])}); "
            f"{np.count_nonzero(bad)} bad {scope}: every normal needs a finite, non-zero direction"
        )
    # Valid but too large or small for float32 squares: hand the kernels unit vectors.
    fixed = n.astype(np.float64)
    fixed[suspect] /= a[suspect].max(axis=-1, keepdims=True)
    fixed[suspect] /= np.linalg.norm(fixed[suspect], axis=-1, keepdims=True)
    return fixed


def irradiance(coeffs, normals, reference: bool = False) -> np.ndarray:
    """Irradiance E(n) = Σ Â_l L_lm Y_lm(n) (Ramamoorthi & Hanrahan 2001, eq. 7).

    Parameters
    ----------
    coeffs : array_like, shape (..., 9, 3)
        Raw radiance projections (CONVENTIONS §2).
    normals : array_like, shape (..., 3)
        Directions, normalised here; a zero or non-finite normal is an error naming its index.
        The batch shapes of ``coeffs`` and ``normals`` broadcast together.
    reference : bool
        Run the float64 NumPy mirror instead of the kernel.

    Returns
    -------
    ndarray, shape (broadcast batch, 3), float32 (float64 with ``reference=True``)
        Irradiance in the unit of the radiance times steradians (a constant sky L gives π·L).
    """
    c = np.asarray(coeffs)
    if c.shape[-2:] != (sh.SH_COUNT, 3):
        raise ShgridError(f"coefficients have shape {c.shape}, expected (..., 9, 3)")
    n = check_normals(normals)
    batch = np.broadcast_shapes(c.shape[:-2], n.shape[:-1])
    if reference:
        from ..reference import irradiance as ref

        return ref(c, n)
    count = int(np.prod(batch))
    normals32 = np.ascontiguousarray(np.broadcast_to(n, batch + (3,)), dtype=np.float32).reshape(-1, 3)
    if c.ndim == 2:  # one set of coefficients for every normal
        coeffs32, stride = np.ascontiguousarray(c.reshape(sh.SH_COUNT, 3), dtype=np.float32), 0
    else:
        coeffs32 = np.ascontiguousarray(np.broadcast_to(c, batch + (sh.SH_COUNT, 3)), dtype=np.float32)
        stride = 27
    out = np.empty((count, 3), dtype=np.float32)
    if count == 0:
        return out.reshape(batch + (3,))
    queue = cl.get_queue()
    kern = cl.kernel("irradiance.cl", "irradiance", sh.kernel_defines())
    dst = cl.empty_buffer(out.nbytes)
    cbuf, nbuf = cl.to_device(coeffs32), cl.to_device(normals32)  # held: set_args keeps no reference
    kern.set_args(cbuf, np.int32(stride), nbuf, dst, np.int32(count))
    cl.run(kern, queue, (count,))
    cl.read_back(queue, dst, out)
    return out.reshape(batch + (3,))
