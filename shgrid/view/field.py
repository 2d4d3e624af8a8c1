"""The probe field view: a small sphere at every probe, each lit by that probe alone.

Each vertex of a probe's sphere is coloured by the probe's own order-2 irradiance in the
direction of the vertex normal: the probe's light on a white diffuse ball (radiance E/π, ρ = 1).
Invalid probes are grey wireframes with a red cross.
"""

from __future__ import annotations

import math

import numpy as np

from ..core import sh
from ..core.errors import ShgridError
from .added import Added, add_mesh
from .meshes import icosphere
from .tonemap import DEFAULT_TONEMAP, add_tone_bar, check_exposure, check_tonemap, to_display

INVALID_STYLES = ("cross", "shaded", "hidden")

# Glyph spheres: icosphere subdivision by how many probes are drawn, so that a 32³ grid stays one
# mesh of ~1.4 M vertices (42 per sphere) that a software renderer still turns interactively;
# order-2 SH is so smooth that 42 vertices with colour interpolation show it faithfully.
GLYPH_SUBDIVISIONS = ((512, 3), (8192, 2), (None, 1))  # (at most this many probes, icosphere nsub)
GLYPH_RADIUS_FRACTION = 0.25  # default sphere radius × the probe spacing: spheres half a cell wide
INVALID_GREY = (0.55, 0.55, 0.55)
INVALID_RED = (0.9, 0.1, 0.1)
RELOCATED_YELLOW = (0.95, 0.8, 0.1)  # the line from a relocated probe's grid point to where it stands


def _glyph_nsub(count: int) -> int:
    for limit, nsub in GLYPH_SUBDIVISIONS:
        if limit is None or count <= limit:
            return nsub
    return 1


def _merged_glyphs(centres, radius, tpl_pts, tpl_faces):
    """One PolyData of P spheres: points (P·V, 3), faces offset per sphere, normals = template's."""
    import pyvista as pv

    p, v = len(centres), len(tpl_pts)
    pts = (centres[:, None, :] + radius * tpl_pts[None]).reshape(-1, 3)
    faces = (tpl_faces[None] + (np.arange(p, dtype=np.int64) * v)[:, None, None]).reshape(-1, 3)
    mesh = pv.PolyData.from_regular_faces(pts, faces)
    mesh.point_data["Normals"] = np.tile(tpl_pts, (p, 1)).astype(np.float32)
    return mesh


def _probe_radiance(coeffs, directions, window="none"):
    """E(n)/π for probes (P, 9, 3) at template directions (V, 3) → (P, V, 3) float64, windowed."""
    from ..volume.options import window_factors

    s1, s2 = window_factors(window)
    sigma = np.array([1.0, s1, s1, s1, s2, s2, s2, s2, s2])
    y = sh.basis(directions) * sh.A_HAT * sigma / np.pi  # (V, 9): white ball, ρ = 1 → E/π
    return np.einsum("vk,pkc->pvc", y, np.asarray(coeffs, dtype=np.float64))


def _default_radius(volume, subsample: int) -> float:
    s = volume.grid.spacing
    s = s[s > 0]
    if s.size:
        return float(GLYPH_RADIUS_FRACTION * s.min() * subsample)
    ext = np.array(volume.grid.bounds_max) - np.array(volume.grid.bounds_min)
    return float(0.05 * np.linalg.norm(ext)) or 0.1


def add_probe_field(plotter, volume, radius=None, subsample: int = 1, exposure: float = 0.0,
                    tonemap: str = DEFAULT_TONEMAP, invalid_style: str = "cross", quantity: str = "radiance",
                    layer: str = "total", window: str = "none", scalar_bar: bool = True) -> Added:
    """A sphere at every probe, lit by that probe alone.

    A probe the bake relocated (the volume's ``relocation`` layer) is drawn where it stands, with a
    yellow line from its grid point to it.

    Each vertex of a probe's sphere gets the probe's own order-2 irradiance E(n) for the vertex
    normal n (not interpolated between probes), shown as the exitant radiance E/π of a white
    diffuse ball (ρ = 1), or as E. All spheres form one merged mesh (one actor), with colours
    computed at once from the template's basis values times every probe's coefficients.

    Parameters
    ----------
    plotter : pyvista.Plotter
    volume : ProbeVolume
    radius : float, optional
        Sphere radius in metres; default a quarter of the smallest probe spacing times
        ``subsample`` (spheres half a cell wide).
    subsample : int
        Draw every ``subsample``-th probe along each axis (big grids).
    exposure : float
        Stops (EV), see :func:`to_display`.
    tonemap : {"aces", "reinhard", "clip"}
    invalid_style : {"cross", "shaded", "hidden"}
        Probes with validity 0: ``"cross"`` a grey wireframe sphere with a red cross (default);
        ``"shaded"`` coloured like the others (what the rejected probe saw), with the red cross;
        ``"hidden"`` not drawn. Partly valid probes are drawn like valid ones.
    quantity : {"radiance", "irradiance"}
        E/π in W/(sr·m²) (default) or E in W/m².
    layer : {"total", "indirect"}
    window : {"none", "hann", "lanczos"}
        Ringing control on bands 1 and 2, as in queries.
    scalar_bar : bool

    Returns
    -------
    Added
        ``actors``/``meshes`` ``"glyphs"`` (point arrays ``radiance`` or ``irradiance`` (P·V, 3)
        float32, ``colour`` (P·V, 3) uint8, ``probe`` (P·V,) int64, ``Normals``) and, where invalid
        probes are drawn, ``"invalid"`` (lines and wireframe; cell array ``colour``, ``probe``);
        with relocated probes among those drawn, ``"relocation"`` (one line per moved probe from its
        grid point to its position; cell arrays ``colour``, ``probe``).
    """
    if invalid_style not in INVALID_STYLES:
        raise ShgridError(f"unknown invalid-probe style {invalid_style!r}: use one of {', '.join(INVALID_STYLES)}")
    if quantity not in ("radiance", "irradiance"):
        raise ShgridError(f"the probe field shows radiance (E/pi) or irradiance, not {quantity!r}")
    if int(subsample) != subsample or subsample < 1:
        raise ShgridError(f"subsample must be a whole number >= 1, got {subsample!r}")
    subsample = int(subsample)
    check_exposure(exposure)
    check_tonemap(tonemap)
    radius = _default_radius(volume, subsample) if radius is None else float(radius)
    if not (math.isfinite(radius) and radius > 0):
        raise ShgridError(f"probe sphere radius must be a positive number of metres, got {radius!r}")

    s = slice(None, None, subsample)
    nz, ny, nx = volume.grid.shape
    flat = np.arange(nx * ny * nz).reshape(nz, ny, nx)[s, s, s].reshape(-1)
    grid_points = volume.grid.positions().reshape(-1, 3)[flat]
    centres = volume.probe_positions()[flat]
    coeffs = volume.layer(layer).reshape(-1, 9, 3)[flat]
    invalid = volume.validity.reshape(-1)[flat] == 0
    shown = ~invalid if invalid_style in ("cross", "hidden") else np.ones(len(flat), bool)

    added = Added()
    tpl_pts, tpl_faces = icosphere(_glyph_nsub(int(shown.sum())))
    values = np.zeros((0, 3))
    if shown.any():
        lin = _probe_radiance(coeffs[shown], tpl_pts, window)
        if quantity == "irradiance":
            lin = lin * np.pi
        mesh = _merged_glyphs(centres[shown], radius, tpl_pts, tpl_faces)
        values = lin.reshape(-1, 3)
        mesh.point_data[quantity] = values.astype(np.float32)
        mesh.point_data["colour"] = to_display(values, exposure, tonemap)
        mesh.point_data["probe"] = np.repeat(flat[shown], len(tpl_pts))
        added.meshes["glyphs"] = mesh
        added.actors["glyphs"] = add_mesh(plotter, mesh, scalars="colour", rgb=True, lighting=False,
                                          show_scalar_bar=False)
    if invalid.any() and invalid_style != "hidden":
        added.meshes["invalid"] = _invalid_marks(centres[invalid], radius, flat[invalid],
                                                 wireframe=invalid_style == "cross")
        added.actors["invalid"] = add_mesh(plotter, added.meshes["invalid"], scalars="colour", rgb=True,
                                           style="wireframe", line_width=3, lighting=False,
                                           show_scalar_bar=False)
    moved = volume.relocated[flat] & (shown | (invalid_style != "hidden"))
    if moved.any():
        added.meshes["relocation"] = _relocation_lines(grid_points[moved], centres[moved], flat[moved])
        added.actors["relocation"] = add_mesh(plotter, added.meshes["relocation"], scalars="colour", rgb=True,
                                              line_width=2, lighting=False, show_scalar_bar=False)
    if scalar_bar and values.size:
        title = "probes: radiance E/pi, W/(sr·m²)" if quantity == "radiance" else "probes: irradiance, W/m²"
        added.scalar_bar = add_tone_bar(plotter, title, values, exposure, tonemap)
    return added


def _relocation_lines(starts, ends, flat):
    """One segment per relocated probe, from its grid point to where it stands (cell arrays
    ``colour`` uint8, ``probe`` flat index)."""
    import pyvista as pv

    pts = np.stack([starts, ends], axis=1).reshape(-1, 3)
    idx = np.arange(len(pts)).reshape(-1, 2)
    lines = pv.PolyData(pts, lines=np.column_stack([np.full(len(idx), 2), idx]).reshape(-1))
    lines.cell_data["colour"] = np.tile(np.round(np.array(RELOCATED_YELLOW) * 255).astype(np.uint8), (len(idx), 1))
    lines.cell_data["probe"] = np.asarray(flat, np.int64)
    return lines


def _invalid_marks(centres, radius, flat, wireframe: bool):
    """A red 3D cross through each invalid probe and, with ``wireframe``, a grey icosahedron around it.

    Cell arrays ``colour`` (uint8) and ``probe`` (flat index), so one actor draws both.
    """
    import pyvista as pv

    count = len(centres)
    # Per probe, three segments along the axes, 1.3 radii either side of the centre.
    arms = 1.3 * radius * np.eye(3)
    ends = np.stack([centres[:, None] - arms[None], centres[:, None] + arms[None]], axis=2)  # (P, 3, 2, 3)
    idx = np.arange(count * 6).reshape(-1, 2)
    lines = np.column_stack([np.full(len(idx), 2), idx]).reshape(-1)
    cross = pv.PolyData(ends.reshape(-1, 3), lines=lines)
    cross.cell_data["colour"] = np.tile(np.round(np.array(INVALID_RED) * 255).astype(np.uint8), (cross.n_cells, 1))
    cross.cell_data["probe"] = np.repeat(np.asarray(flat, np.int64), 3)
    if not wireframe:
        return cross
    tpl_pts, tpl_faces = icosphere(0)  # an icosahedron: few, clearly separate lines
    sph = _merged_glyphs(centres, radius, tpl_pts, tpl_faces)
    sph.point_data.clear()
    sph.cell_data["colour"] = np.tile(np.round(np.array(INVALID_GREY) * 255).astype(np.uint8), (sph.n_cells, 1))
    sph.cell_data["probe"] = np.repeat(np.asarray(flat, np.int64), len(tpl_faces))
    return sph.merge(cross, merge_points=False)
