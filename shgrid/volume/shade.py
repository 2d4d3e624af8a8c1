"""Shade meshes with a probe volume: per-vertex irradiance, radiosity and exitant radiance.

Any mesh pyvista reads is shaded at its own vertices with its own vertex normals (computed when
it has none) and one albedo ρ for the whole mesh. A glTF mesh (.gltf/.glb, read by
:func:`shgrid.scene.gltf.read_gltf`, as a bake reads it) is shaded with its own materials instead:
at each vertex ρ = albedo factor × albedo texture at the vertex's UV × COLOR_0
(:meth:`shgrid.scene.material.Material.evaluate`, the bake's textures, resampled to the texture
budget). A glTF vertex that triangles share can need one ρ per triangle (a UV seam, a material
border), so the glTF's mesh is written **unshared**: three points per triangle, point 3t + k
being corner k of triangle t of the file's default scene in world space, each with its own
material's ρ, its UV and colour, and the file's NORMAL (its face normal where a primitive has
none, as glTF asks).
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.color import srgb_encode
from ..core.errors import ShgridError, ShgridWarning
from ..core.fileio import atomic_output
from ..io.vtkquiet import quiet_vtk
from .options import QueryOptions

MESH_OUTPUTS = (".vtp", ".ply")
DEFAULT_ALBEDO = (0.8, 0.8, 0.8)  # ρ of meshes without materials shgrid reads
GLTF_MESHES = (".gltf", ".glb")   # shaded with their own materials


@dataclass(frozen=True)
class GltfSurface:
    """A glTF file's triangles as an unshared mesh (see the module docstring).

    Attributes
    ----------
    mesh : pyvista.PolyData
        3 T points (point 3t + k = corner k of triangle t) and T triangles.
    normals : ndarray, shape (3 T, 3), float64
        Unit normals: the file's NORMAL, else the triangle's face normal (counter-clockwise front).
    albedo : ndarray, shape (3 T, 3), float64
        ρ of each corner by its material, UV sets and COLOR_0.
    no_normal : int
        Corners with neither (degenerate triangles without NORMAL): given +Y.
    bad_normal : int
        Corners whose NORMAL in the file is not finite: given their face normal.
    """

    mesh: object
    normals: np.ndarray
    albedo: np.ndarray
    no_normal: int
    bad_normal: int


def corner_albedo(content) -> np.ndarray:
    """ρ (T, 3, 3) float64 at every triangle corner of a glTF's content (``read_gltf``): its
    material's :meth:`~shgrid.scene.material.Material.evaluate` at the corner's UV sets and
    COLOR_0 (albedo factor × albedo texture × vertex colour)."""
    t = len(content.triangles)
    out = np.zeros((t, 3, 3))
    for i, m in enumerate(content.materials):
        rows = np.flatnonzero(content.tri_material == i)
        if not len(rows):
            continue
        n = 3 * len(rows)
        uv = None if content.tri_uv is None else content.tri_uv[rows].reshape(n, -1, 2)
        color = None if content.tri_color is None else content.tri_color[rows].reshape(n, 4)
        if uv is None and color is None:
            albedo = np.broadcast_to(np.asarray(m.albedo, np.float64), (n, 3))
        else:
            albedo = m.evaluate(uv, color)[0]
        out[rows] = albedo.reshape(len(rows), 3, 3)
    return out


def read_gltf_surface(path) -> GltfSurface:
    """A glTF file as :class:`GltfSurface`; one-line errors (naming the key) for a bad file."""
    import pyvista as pv

    from ..scene.gltf import read_gltf

    path = os.fspath(path)
    if not os.path.isfile(path):
        raise ShgridError(f"{path}: no such file; check the path")
    content = read_gltf(path, normals=True)
    tris = np.asarray(content.triangles, np.float64)
    if not len(tris):
        raise ShgridError(f"{path}: the glTF's scene has no triangles to shade; export the meshes")
    t = len(tris)
    face = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    length = np.linalg.norm(face, axis=1, keepdims=True)
    face = np.where(length > 0, face / np.where(length > 0, length, 1.0), 0.0)
    normals = np.asarray(content.tri_normal, np.float64).copy()
    bad = ~np.isfinite(normals).all(axis=2)
    absent = bad | (np.linalg.norm(np.where(bad[..., None], 0.0, normals), axis=2) == 0)
    normals[absent] = np.broadcast_to(face[:, None, :], normals.shape)[absent]
    none = np.linalg.norm(normals, axis=2) == 0
    normals[none] = (0.0, 1.0, 0.0)
    faces = np.column_stack([np.full(t, 3), np.arange(3 * t).reshape(t, 3)]).reshape(-1)
    mesh = pv.PolyData(tris.reshape(-1, 3), faces=faces)
    return GltfSurface(mesh, normals.reshape(-1, 3), corner_albedo(content).reshape(-1, 3),
                       int(none.sum()), int(bad.sum()))


def read_mesh(path):
    """Any surface mesh pyvista reads, as PolyData; one-line errors for missing or unreadable files."""
    import pyvista as pv

    path = os.fspath(path)
    if not os.path.isfile(path):
        raise ShgridError(f"{path}: no such file; check the path")
    try:
        # pyvista warns and VTK prints before a reader fails; the user gets our one line instead.
        with warnings.catch_warnings(), pv.vtk_verbosity("off"), quiet_vtk():
            warnings.simplefilter("ignore")
            mesh = pv.read(path)
    except Exception as e:
        raise ShgridError(f"{path}: cannot read the mesh ({' '.join(str(e).split())[:120]}); "
                          "use a format pyvista reads (OBJ, PLY, STL, VTK, VTP, glTF ...)") from None
    if isinstance(mesh, pv.MultiBlock):
        mesh = mesh.combine()
    if not isinstance(mesh, pv.PolyData):
        mesh = mesh.extract_surface()
    if mesh.n_points == 0 or mesh.n_cells == 0:
        raise ShgridError(f"{path}: the mesh is empty (0 points or faces): nothing in it, or not a valid "
                          f"{Path(path).suffix or 'mesh'} file; re-export the mesh")
    if not np.isfinite(mesh.points).all():
        raise ShgridError(f"{path}: the mesh has non-finite (NaN/Inf) vertex positions; fix or re-export the mesh")
    return mesh


def vertex_normals(mesh) -> tuple[np.ndarray, int]:
    """The mesh's vertex normals, computed (front = counter-clockwise) when it has none.

    Returns (normals (N, 3) float64, count of vertices that had none and were given +Y).
    """
    normals = mesh.point_data.get("Normals")
    if normals is None:
        computed = mesh.compute_normals(cell_normals=False, point_normals=True, split_vertices=False,
                                        consistent_normals=False, auto_orient_normals=False)
        normals = computed.point_data["Normals"]
    n = np.array(normals, dtype=np.float64)
    bad = ~np.isfinite(n).all(axis=1) | (np.linalg.norm(n, axis=1) == 0)
    n[bad] = (0.0, 1.0, 0.0)
    return n, int(bad.sum())


def _write_ply(path, mesh, arrays: dict) -> None:
    """Binary little-endian PLY: x y z nx ny nz, float RGB triples per array, sRGB colour, faces."""
    faces = mesh.faces.reshape(-1) if mesh.is_all_triangles else mesh.triangulate().faces.reshape(-1)
    tri = faces.reshape(-1, 4)[:, 1:].astype(np.int32)
    cols = [("x", mesh.points[:, 0]), ("y", mesh.points[:, 1]), ("z", mesh.points[:, 2])]
    normals = arrays.pop("Normals")
    cols += [(f"n{a}", normals[:, i]) for i, a in enumerate("xyz")]
    for name, a in arrays.items():
        cols += [(f"{name}_{c}", a[:, i]) for i, c in enumerate("rgb")]
    # A displayable colour: the exitant radiance, clipped, sRGB-encoded.
    srgb = srgb_encode(arrays["radiance"])
    rgb8 = np.round(srgb * 255).astype(np.uint8)
    vert = np.empty(mesh.n_points, dtype=[(n, "<f4") for n, _ in cols] + [("red", "u1"), ("green", "u1"), ("blue", "u1")])
    for n, v in cols:
        vert[n] = v
    for i, c in enumerate(("red", "green", "blue")):
        vert[c] = rgb8[:, i]
    face = np.empty(len(tri), dtype=[("n", "u1"), ("v", "<i4", (3,))])
    face["n"] = 3
    face["v"] = tri
    header = ["ply", "format binary_little_endian 1.0", "comment shgrid shade", f"element vertex {mesh.n_points}"]
    header += [f"property float {n}" for n, _ in cols] + ["property uchar red", "property uchar green", "property uchar blue"]
    header += [f"element face {len(tri)}", "property list uchar int vertex_indices", "end_header"]
    with open(path, "wb") as f:
        f.write(("\n".join(header) + "\n").encode("ascii"))
        f.write(vert.tobytes())
        f.write(face.tobytes())


def _write_vtp(path, mesh) -> None:
    """``mesh.save(path)``'s bytes (binary, zlib-compressed XML PolyData), written by Python.

    VTK's XML writer crashes the process (SIGSEGV) when the disk refuses a write (a full disk, a
    file-size limit): it writes into memory here, and Python's write fails with an error instead."""
    from vtkmodules.vtkIOXML import vtkXMLPolyDataWriter

    writer = vtkXMLPolyDataWriter()
    writer.SetInputData(mesh)
    writer.SetDataModeToBinary()  # pyvista's defaults: binary (base64), zlib
    writer.SetCompressorTypeToZLib()
    writer.SetWriteToOutputString(True)
    if not writer.Write():
        raise ShgridError(f"{path}: VTK could not write the shaded mesh")
    with open(path, "wb") as f:
        f.write(writer.GetOutputString().encode("latin-1"))


def _shaded_bytes(mesh, arrays) -> int:
    """About the bytes of the shaded mesh file: points, arrays and triangles, uncompressed."""
    return int(mesh.points.nbytes + sum(a.nbytes for a in arrays.values()) + 16 * mesh.n_cells + 4096)


def shade_mesh(volume, mesh_path, out_path, albedo=None, options: QueryOptions | None = None, **query) -> str:
    """Write a copy of a mesh with point arrays ``irradiance``, ``radiosity``, ``radiance`` (RGB).

    Parameters
    ----------
    volume : ProbeVolume
    mesh_path, out_path : str
        Input mesh (any format pyvista reads) and output ``.vtp`` or ``.ply`` (written atomically).
        A glTF mesh (.gltf/.glb) is written unshared, three points per triangle (module docstring).
    albedo : (3,), optional
        ρ for every vertex: radiosity = ρ·E, radiance = ρ·E/π. Default: a glTF mesh's own
        materials at each vertex (albedo factor × albedo texture × COLOR_0), else
        :data:`DEFAULT_ALBEDO`. Given, it replaces a glTF's materials too.
    options : QueryOptions, optional
        How the irradiance is queried (window, clamp, offset, layer, leak, direct light); its
        quantity stays irradiance, since all three are written.
    **query
        Or the same as keywords of :meth:`ProbeVolume.irradiance`.

    Returns a one-line summary.
    """
    options = QueryOptions.from_keywords(options, **query)
    if options.quantity != "irradiance":
        raise ShgridError(f"shade_mesh writes irradiance, radiosity and radiance itself; leave the query's "
                          f"quantity at irradiance, not {options.quantity!r}")
    out_path = os.fspath(out_path)
    suffix = Path(out_path).suffix.lower()
    if suffix not in MESH_OUTPUTS:
        raise ShgridError(f"{out_path}: unknown mesh output type {suffix or '(none)'!r}; use .vtp or .ply")
    rho = None
    if albedo is not None:
        rho = np.asarray(albedo, dtype=np.float64)
        if rho.shape != (3,) or (rho < 0).any() or not np.isfinite(rho).all():
            raise ShgridError(f"--albedo must be three non-negative numbers, got {albedo!r}")
    folder = os.path.dirname(os.path.abspath(out_path))
    if not os.path.isdir(folder):
        raise ShgridError(f"{out_path}: output folder {folder} does not exist; create it first")
    gltf = Path(os.fspath(mesh_path)).suffix.lower() in GLTF_MESHES
    if gltf:
        surface = read_gltf_surface(mesh_path)
        mesh, normals = surface.mesh, surface.normals
        if surface.bad_normal:
            warnings.warn(f"{mesh_path}: {surface.bad_normal} vertex normals (NORMAL) are not finite; shaded with "
                          "their triangles' face normals", ShgridWarning, stacklevel=2)
        if surface.no_normal:
            warnings.warn(f"{mesh_path}: {surface.no_normal} vertices of degenerate triangles have no normal; "
                          "shaded as +Y", ShgridWarning, stacklevel=2)
        rho = surface.albedo if rho is None else rho
    else:
        mesh = read_mesh(mesh_path)
        normals, missing = vertex_normals(mesh)
        if missing:
            warnings.warn(f"{mesh_path}: {missing} vertices belong to no face and have no normal; shaded as +Y",
                          ShgridWarning, stacklevel=2)
        rho = np.asarray(DEFAULT_ALBEDO, np.float64) if rho is None else rho
    e, outside = volume.irradiance(np.asarray(mesh.points, np.float64), normals, return_outside=True, options=options)
    e = e.astype(np.float32)
    arrays = {"Normals": normals.astype(np.float32), "irradiance": e,
              "radiosity": (e * rho).astype(np.float32), "radiance": (e * rho / np.pi).astype(np.float32)}
    with atomic_output(out_path, _shaded_bytes(mesh, arrays)) as tmp:
        if suffix == ".vtp":
            shaded = mesh.copy()
            for k, v in arrays.items():
                shaded.point_data[k] = v
            _write_vtp(tmp, shaded)
        else:
            _write_ply(tmp, mesh, dict(arrays))
    note = f", {outside} outside the volume (clamped)" if outside else ""
    if gltf:
        source = "the glTF's materials" if albedo is None else "--albedo"
        note = f"; 3 per triangle, albedo from {source}" + note
    return f"{out_path}: {mesh.n_points} vertices shaded (irradiance, radiosity, radiance){note}"
