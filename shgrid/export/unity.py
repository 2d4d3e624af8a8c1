"""Unity: ``SphericalHarmonicsL2`` of every probe, premultiplied as Unity stores them, in Unity's frame.

sh_i = s_i · (Â_l/π) · K_i · L_i, so that Unity's ``ShadeSH9`` returns E/π; Unity's frame is
left-handed, +Y up: shgrid's with one axis negated (``mirror``), which flips the sign s_i of the
basis functions odd in that axis (docs/exports.md).
"""

from __future__ import annotations

import math

import numpy as np

from ..core import sh
from ..core.errors import ShgridError
from .common import EXPORT_VERSION, json_floats, provenance, write_json

# Basis constants K_i of shgrid's order-2 basis, per coefficient (sh.basis = K_i · P_i(x, y, z)).
BASIS_CONSTANTS = np.array([sh.C00, sh.C1, sh.C1, sh.C1, sh.C2_MIXED, sh.C2_MIXED, sh.C20, sh.C2_MIXED, sh.C22])
# Powers of (x, y, z) in each basis polynomial's terms (1, y, z, x, xy, yz, 3z² − 1, xz, x² − y²):
# the parity of each under a mirror.
BASIS_POWERS = np.array([[0, 0, 0], [0, 1, 0], [0, 0, 1], [1, 0, 0], [1, 1, 0], [0, 1, 1], [0, 0, 2], [1, 0, 1],
                         [2, 0, 0]])
# Unity's frame is left-handed, +Y up: shgrid's with one axis negated. Which one depends on how the
# level reached Unity: "z" (x, y, −z), the usual conversion (FBX import, UniGLTF/UniVRM), or "x"
# (−x, y, z), what UnityGLTF, glTFast and VGltf do with glTF files.
UNITY_MIRRORS = {"z": np.diag([1.0, 1.0, -1.0]), "x": np.diag([-1.0, 1.0, 1.0])}


def mirror_signs(mirror) -> np.ndarray:
    """s_i with Y_i(M n) = s_i · Y_i(n) for a diagonal mirror M (3 × 3, entries ±1), shape (9,)."""
    d = np.diag(np.asarray(mirror, dtype=np.float64))
    return np.prod(d[None, :] ** BASIS_POWERS, axis=1)


def unity_mirror(mirror) -> np.ndarray:
    """The 3 × 3 mirror of ``mirror`` ("z" or "x", :data:`UNITY_MIRRORS`); refuses other names."""
    if mirror not in UNITY_MIRRORS:
        raise ShgridError(f"unknown Unity mirror {mirror!r}: use z (x, y, -z) or x (-x, y, z)")
    return UNITY_MIRRORS[mirror]


def unity_coefficients(coeffs, mirror: str = "z") -> np.ndarray:
    """Unity ``SphericalHarmonicsL2`` values from raw L_lm: (..., 3, 9) float64, [rgb][coefficient].

    sh[c, i] = s_i · (Â_l / π) · K_i · L_i[c]: the basis constant and the cosine lobe over π
    folded in (Sloan's "Stupid SH Tricks", appendix A10, as Unity's manual says), so that
    Unity's ``ShadeSH9`` polynomial sh0 + sh1·y + sh2·z + sh3·x + sh4·xy + sh5·yz
    + sh6·(3z² − 1) + sh7·xz + sh8·(x² − y²) gives E/π at a Unity-frame normal. s_i
    (:func:`mirror_signs`) flips the terms odd in the mirrored axis: ``mirror="z"``, Unity's
    (x, y, z) = shgrid's (x, y, −z), flips L10, L2-1, L21; ``"x"``, (−x, y, z), flips L11, L2-2, L21.
    """
    c = np.asarray(coeffs, dtype=np.float64)
    if c.shape[-2:] != (9, 3):
        raise ShgridError(f"coefficients have shape {c.shape}, expected (..., 9, 3)")
    factor = mirror_signs(unity_mirror(mirror)) * sh.A_HAT / math.pi * BASIS_CONSTANTS
    return np.swapaxes(c * factor[:, None], -1, -2)


def unity_doc(volume, layer: str, mirror: str) -> dict:
    """The ``shgrid-unity-sh9`` document: every probe's index, Unity-frame position, validity and sh."""
    g = volume.grid
    _, ny, nx = g.shape
    m = unity_mirror(mirror)
    coeffs = unity_coefficients(volume.layer(layer), mirror).reshape(-1, 27)
    pos = g.positions().reshape(-1, 3) @ m.T
    at = volume.probe_positions() @ m.T         # where relocated probes were captured
    moved = volume.relocated
    val = volume.validity.reshape(-1)
    probes = []
    for flat in range(g.count):
        i, j, k = flat % nx, (flat // nx) % ny, flat // (nx * ny)
        probe = {"index": [i, j, k], "position": json_floats(pos[flat]), "validity": float(val[flat]),
                 "sh": json_floats(coeffs[flat])}
        if moved[flat]:
            probe["captured_at"] = json_floats(at[flat])
        probes.append(probe)
    lo, hi = np.array(g.bounds_min), np.array(g.bounds_max)
    corners = np.stack([lo, hi]) @ m.T
    return {
        "format": "shgrid-unity-sh9",
        "version": EXPORT_VERSION,
        "type": "UnityEngine.Rendering.SphericalHarmonicsL2",
        "layout": "sh[rgb, i] = probes[n].sh[rgb * 9 + i]; i in Unity's order L00, L1-1, L10, L11, L2-2, "
                  "L2-1, L20, L21, L22 (polynomials 1, y, z, x, xy, yz, 3z^2-1, xz, x^2-y^2)",
        "convention": "premultiplied as Unity stores SphericalHarmonicsL2: ShadeSH9(n) = E(n)/pi "
                      "(linear colour space)",
        "frame": "Unity: left-handed, +Y up; (x, y, z)_unity = " + ("(x, y, -z)" if mirror == "z" else "(-x, y, z)")
                 + "_shgrid for positions and directions",
        "mirror": mirror,
        "order": "n = i + nx * (j + ny * k), (i, j, k) shgrid's grid index",
        "dims": list(g.dims),
        "bounds_min": json_floats(corners.min(axis=0)),
        "bounds_max": json_floats(corners.max(axis=0)),
        "shgrid": provenance(volume, layer),
        "probes": probes,
    }


def write_unity(volume, out_path, layer: str, mirror: str) -> dict:
    """Write :func:`unity_doc` (compact JSON) atomically; returns ``files``, ``probes``, ``summary``."""
    write_json(out_path, unity_doc(volume, layer, mirror), compact=True)
    return {"files": [out_path], "probes": volume.grid.count,
            "summary": f"{out_path}: {volume.grid.count} Unity SphericalHarmonicsL2 probes, layer {layer}, "
                       f"mirror {mirror}"}
