"""The commands on a probe volume: ``shgrid info``, ``query``, ``shade``, ``assemble`` and ``export``."""

from __future__ import annotations

from ..core.errors import ShgridError
from ..export import FORMATS as EXPORT_FORMATS, UNITY_MIRRORS
from ..volume import LAYERS
from ..volume.query import QUERY_CHUNK
from .common import add_force, load_volume
from .lookup import add_lookup_options, add_query_options, query_options


def cmd_info(args) -> int:
    import json

    vol = load_volume(args.volume)
    info = vol.info()
    if args.json:
        print(json.dumps(info, indent=1))
        return 0
    nx, ny, nz = info["dims"]

    def v3(v):
        return "(" + ", ".join(f"{x:.4g}" for x in v) + ")"

    print(f"{args.volume}")
    print(f"  dims          {nx} x {ny} x {nz} = {info['probes']} probes")
    print(f"  bounds        {v3(info['bounds_min'])} .. {v3(info['bounds_max'])} m")
    print(f"  spacing       {v3(info['spacing'])} m")
    print(f"  invalid       {info['invalid_probes']} probes (validity 0), {info['partly_valid_probes']} partly valid")
    if "relocation" in info["layers"]:
        print(f"  relocated     {info['relocated_probes']} probes moved off their grid point by the bake "
              f"({info['relocated_invalid']} still invalid), at most {info['max_relocation']:.2f} x the spacing")
    print(f"  irradiance    min {v3(info['irradiance_min'])}  max {v3(info['irradiance_max'])} (RGB, over "
          f"{info['directions_checked']} directions per probe)")
    print(f"  negative E    {info['probes_with_negative_irradiance']} probes have directions with negative "
          "irradiance (try --window hann or --clamp-negative in queries)")
    print(f"  negative L    {info['probes_with_negative_radiance']} probes have directions where the order-2 "
          "radiance goes negative")
    print(f"  layers        {', '.join(info['layers'])}")
    meta = info["meta"]
    noise = meta.get("noise")
    if isinstance(noise, dict) and all(isinstance(noise.get(k), (int, float)) for k in ("median", "p90")):
        print(f"  noise         {100 * noise['median']:.2f} % median, {100 * noise['p90']:.2f} % p90 over probes of "
              "their reflected light (half the spread of two half-sample estimates: an upper estimate)")
    traced = meta.get("traced_rays")
    if isinstance(traced, (int, float)) and not isinstance(traced, bool) and info["probes"]:
        print(f"  rays          {traced / info['probes']:,.0f} traced per probe (meta.traced_rays / probes)")
    for key, value in sorted(meta.items()):
        print(f"  meta.{key:<8} {json.dumps(value) if not isinstance(value, str) else value}")
    return 0


def cmd_query(args) -> int:
    import dataclasses

    from ..core.fileio import check_output_path
    from ..volume.query_stream import query_file

    check_output_path(args.output, (".npy", ".csv"))
    if args.chunk < 1:
        raise ShgridError(f"--chunk must be at least 1 point, got {args.chunk}")
    albedo = None if args.albedo is None else tuple(args.albedo)
    if args.quantity != "irradiance" and albedo is None:
        raise ShgridError(f"--quantity {args.quantity} needs --albedo R G B (the surface reflectance)")
    options = dataclasses.replace(query_options(args, args.quantity, albedo), half=args.half)
    vol = load_volume(args.volume)
    count, outside = query_file(vol, args.points, args.output, options, chunk=args.chunk,
                                reorder=not args.no_reorder, progress=True)
    note = f"; {outside} outside the volume, clamped to its box" if outside else ""
    print(f"{args.output}: {args.quantity} at {count} points{note}")
    return 0


def cmd_shade(args) -> int:
    from ..volume.shade import shade_mesh

    vol = load_volume(args.volume)
    albedo = None if args.albedo is None else tuple(args.albedo)
    summary = shade_mesh(vol, args.mesh, args.output, albedo=albedo, options=query_options(args))
    print(summary)
    return 0


def cmd_assemble(args) -> int:
    from ..volume.assembly import assemble
    from ..core.fileio import check_output_path
    from ..core.grid import Grid

    check_output_path(args.output, (".exr", ".npz"))
    try:  # the box and dims are refused before the coefficients are read
        Grid(tuple(args.min), tuple(args.max), tuple(args.dims))
    except ShgridError as e:
        raise ShgridError(f"--min/--max/--dims: {e}") from None
    vol = assemble(args.coeffs, args.min, args.max, args.dims, pattern=args.pattern)
    vol.save(args.output, half=args.half)
    print(f"{args.output}: {vol.grid.count} probes, dims {' x '.join(map(str, vol.grid.dims))}")
    return 0


def cmd_export(args) -> int:
    from ..export import check_export, export

    probe = tuple(args.probe) if args.probe else None
    position = tuple(args.position) if args.position else None
    check_export(args.to, args.output, probe, position, args.layer, args.half, args.mirror)  # before loading
    if args.to == "threejs":  # its texels go beside OUT.json, and are kept unless --force too
        from ..export import sidecar_path
        from ..core.fileio import check_new_output

        check_new_output(sidecar_path(args.output), args.force)
    vol = load_volume(args.volume)
    result = export(vol, args.to, args.output, probe=probe, position=position, layer=args.layer, half=args.half,
                    mirror=args.mirror)
    print(result["summary"])
    return 0


def add_info(sub) -> None:
    """Register ``shgrid info``."""
    inf = sub.add_parser("info", help="summarise a probe volume (.exr or .npz)")
    inf.add_argument("volume", metavar="VOLUME")
    inf.add_argument("--json", action="store_true", help="print the facts as JSON")
    inf.set_defaults(func=cmd_info)


def add_query(sub) -> None:
    """Register ``shgrid query``."""
    q = sub.add_parser(
        "query",
        help="irradiance at points from a probe volume",
        description="Trilinear interpolation of the 8 probes around each point (invalid probes left out), "
        "then the irradiance polynomial. POINTS is .npy (N, 6) = position, normal, or .csv with header "
        "px,py,pz,nx,ny,nz; OUT is .npy (N, 3) float32 or .csv. Points outside the volume are clamped. "
        "Any N: points are read, answered and written --chunk at a time (memory bounded by the chunk), "
        "with a progress bar on a terminal.",
    )
    q.add_argument("volume", metavar="VOLUME")
    q.add_argument("points", metavar="POINTS")
    q.add_argument("-o", "--output", required=True, metavar="OUT")
    add_query_options(q)
    q.add_argument("--half", action="store_true",
                   help="probe records as half floats on the device: half the memory traffic, coefficients "
                   "rounded to float16 (relative error <= 2^-11 each; docs/queries.md)")
    q.add_argument("--chunk", type=int, default=QUERY_CHUNK, metavar="N",
                   help=f"points read, answered and written at a time (default {QUERY_CHUNK})")
    q.add_argument("--no-reorder", action="store_true",
                   help="visit the points in the input's order (the default sorts each chunk by probe cell "
                   "so neighbours share cached probes; the results are the same bits)")
    add_force(q)
    q.set_defaults(func=cmd_query)


def add_shade(sub) -> None:
    """Register ``shgrid shade``."""
    sh_ = sub.add_parser(
        "shade",
        help="per-vertex irradiance, radiosity and radiance on a mesh",
        description="Shade a copy of MESH (any format pyvista reads) with the volume at its vertices, "
        "using its vertex normals (computed when missing). OUT is .vtp or .ply with point arrays "
        "irradiance E, radiosity albedo*E and radiance albedo*E/pi (RGB). A glTF MESH (.gltf/.glb) takes its "
        "albedo from its own materials at each vertex (albedo factor x albedo texture at the vertex's UV x "
        "COLOR_0) and is written unshared: 3 points per triangle, each with its own material, UV, colour "
        "and the file's NORMAL (the face normal where there is none).",
    )
    sh_.add_argument("volume", metavar="VOLUME")
    sh_.add_argument("mesh", metavar="MESH")
    sh_.add_argument("-o", "--output", required=True, metavar="OUT")
    sh_.add_argument("--albedo", type=float, nargs=3, default=None, metavar=("R", "G", "B"),
                     help="surface reflectance for every vertex; given, it wins over a glTF's materials "
                     "(default: a glTF's materials, 0.8 0.8 0.8 for other meshes)")
    add_lookup_options(sh_)
    add_force(sh_)
    sh_.set_defaults(func=cmd_shade)


def add_assemble(sub) -> None:
    """Register ``shgrid assemble``."""
    a = sub.add_parser(
        "assemble",
        help="build a volume from per-probe coefficients (shgrid project output)",
        description="COEFFS is the .npz of 'shgrid project' over probe cube maps named by grid index "
        "(the last three integers of each input's file name are i j k, e.g. probe_3_0_7.exr), or a "
        ".npy (N, 9, 3) in flat order i + nx*(j + ny*k).",
    )
    a.add_argument("coeffs", metavar="COEFFS")
    a.add_argument("--min", type=float, nargs=3, required=True, metavar=("X", "Y", "Z"))
    a.add_argument("--max", type=float, nargs=3, required=True, metavar=("X", "Y", "Z"))
    a.add_argument("--dims", type=int, nargs=3, required=True, metavar=("NX", "NY", "NZ"))
    a.add_argument("--pattern", default=None,
                   help="regular expression with groups i, j, k matched against input names "
                   r"(default: the last three integers, e.g. '(?P<i>\d+)_(?P<j>\d+)_(?P<k>\d+)')")
    a.add_argument("--half", action="store_true", help="store half floats in the .exr")
    a.add_argument("-o", "--output", required=True, metavar="VOLUME", help="VOLUME.exr or .npz")
    add_force(a)
    a.set_defaults(func=cmd_assemble)


def add_export(sub) -> None:
    """Register ``shgrid export``."""
    ex = sub.add_parser(
        "export",
        help="write a volume, or one probe, for three.js, Unity or glTF (or as .npz)",
        description="Convert the volume's SH to another engine's convention (docs/exports.md): threejs "
        "(LightProbeGrid atlas: OUT.json + OUT.bin), threejs-probe (LightProbe JSON of one probe), unity "
        "(SphericalHarmonicsL2 per probe, left-handed frame, .json), gltf (a glTF asset with one "
        "EXT_lights_image_based light of one probe, as Babylon.js loads it: .gltf or .glb), npz (the volume, "
        "CONVENTIONS section 6).",
    )
    ex.add_argument("volume", metavar="VOLUME")
    ex.add_argument("--to", required=True, choices=EXPORT_FORMATS,
                    metavar="FORMAT", help="threejs, threejs-probe, unity, gltf or npz")
    ex.add_argument("-o", "--output", required=True, metavar="OUT",
                    help="OUT.json (OUT.npz for npz, OUT.gltf or OUT.glb for gltf)")
    one = ex.add_mutually_exclusive_group()
    one.add_argument("--probe", type=int, nargs=3, metavar=("I", "J", "K"),
                     help="threejs-probe, gltf: the probe with this grid index")
    one.add_argument("--position", type=float, nargs=3, metavar=("X", "Y", "Z"),
                     help="threejs-probe, gltf: the probes interpolated at this point (metres, inside the box)")
    ex.add_argument("--layer", choices=LAYERS, default="total",
                    help="coefficients to export: total (default) or the indirect. layer")
    ex.add_argument("--half", action="store_true", help="threejs: float16 texels (HalfFloatType) instead of float32")
    ex.add_argument("--mirror", choices=tuple(UNITY_MIRRORS), default=None,
                    help="unity: the axis negated into Unity's frame, as the level was imported: z (default; "
                    "x, y, -z) or x (-x, y, z; UnityGLTF, glTFast)")
    add_force(ex)
    ex.set_defaults(func=cmd_export)
