"""``shgrid bake``: one scene into a volume, or several into a folder."""

from __future__ import annotations

import os
import sys

from ..core.errors import ShgridError
from .common import add_force


def bake_one(args, scene_path, output) -> None:
    """Bake one scene into ``output`` with the command's flags (its checkpoint and its lock,
    ``VOLUME.checkpoint.lock``, beside it)."""
    from ..bake.lock import bake_lock
    from ..core.fileio import check_output_path

    check_output_path(output, (".exr", ".npz"), force=args.force)
    checkpoint = output + ".checkpoint"
    # Held from before --force removes anything until the volume is written: one bake per output.
    with bake_lock(checkpoint, what=output, force=args.force):
        _bake_locked(args, scene_path, output, checkpoint)


def _bake_locked(args, scene_path, output, checkpoint) -> None:
    import shutil

    from ..bake import BakeSettings, RunOptions, bake
    from ..bake.estimate import check_size
    from ..core.errors import OutOfSpaceError
    from ..scene import load_scene

    if args.force and not args.resume and os.path.isdir(checkpoint):
        shutil.rmtree(checkpoint)
    # --dims/--spacing replace the file's probe counts over its grid box (a [grid] may then give
    # only min and max); the scene's content hash covers the grid it is baked with.
    scene = load_scene(scene_path, dims=args.dims, spacing=args.spacing)
    probes = [tuple(p) for p in args.probe] if args.probe else None
    settings = BakeSettings.from_table(scene.bake, where=scene_path).with_overrides(
        {key: getattr(args, key) for key in ("face_size", "bounces", "texel_samples", "light_samples", "seed",
                                             "backface_threshold", "relocate")}, cli=True)
    # The checkpoint outlives the bake until the volume is written (below): a volume that cannot be
    # written leaves every brick, and --resume only assembles it again.
    options = RunOptions(brick_probes=args.brick, save_cubemaps=args.save_cubemaps, cubemap_probes=probes,
                         progress=True, checkpoint=None if args.dask else checkpoint, resume=args.resume,
                         keep_checkpoint=True, dask=args.dask, reproducible=args.reproducible)
    options.check()
    if args.save_cubemaps and not args.force and os.path.isdir(args.save_cubemaps):
        # The probes' cube maps are outputs too: kept unless --force, checked before the bake.
        nx, ny, nz = scene.grid.dims
        wanted = probes if probes is not None else [(i, j, k) for k in range(nz) for j in range(ny) for i in range(nx)]
        for i, j, k in wanted:
            path = os.path.join(args.save_cubemaps, f"probe_{i}_{j}_{k}.exr")
            if os.path.exists(path):
                raise ShgridError(f"{path}: already exists; pass --force to replace it")
    # Room for the checkpoint and the volume, before anything is traced (the bake checks its memory).
    check_size(scene, settings, args.brick, None if args.dask else checkpoint, output, args.half)
    nx, ny, nz = scene.grid.dims
    print(f"baking {scene.name}: {nx} x {ny} x {nz} = {scene.grid.count} probes, face {settings.face_size}, "
          f"bounces {settings.bounces}, {scene.triangle_count:,} triangles", file=sys.stderr)
    resume = "run the same command with --resume"
    try:
        volume, report = bake(scene, settings, options)
    except KeyboardInterrupt:
        if not args.dask and os.path.isdir(checkpoint):
            raise ShgridError(f"interrupted; finished bricks are kept in {checkpoint}: {resume} to continue") from None
        raise
    except OutOfSpaceError as e:
        if args.dask:  # the workers kept the bricks, and they are gone
            raise e.with_then("bake again") from None
        raise e.with_then(f"{resume} (the finished bricks are kept in {checkpoint})") from None
    try:
        volume.save(output, half=args.half)
    except OutOfSpaceError as e:
        if args.dask:
            raise e.with_then("bake again (a --dask bake keeps no checkpoint)") from None
        raise e.with_then(f"{resume}: every brick is kept in {checkpoint}, so it only writes the volume") from None
    except ShgridError as e:
        if args.dask:
            raise
        raise ShgridError(f"{e} (every brick is kept in {checkpoint}: {resume} to write the volume without "
                          "baking again)") from None
    if not args.dask and not args.keep_checkpoint:
        shutil.rmtree(checkpoint, ignore_errors=True)
    secs = report.seconds
    conv = "" if report.converged else f" (not converged: last change {report.changes[-1]:.2%})"
    print(f"{output}: {report.probes} probes, {report.invalid_probes} invalid, "
          f"{report.relocated_probes} relocated, {report.bounces} bounce(s)"
          f"{conv}; {secs['total']:.1f} s ({report.probes / max(secs['total'], 1e-9):.0f} probes/s, "
          f"{report.traced_rays / max(secs['capture'], 1e-9) / 1e6:.1f} M rays/s in the capture)")


def cmd_bake(args) -> int:
    batch = len(args.scene) > 1 or args.output.endswith(os.sep) or os.path.isdir(args.output)
    if not batch:
        bake_one(args, args.scene[0], args.output)
        return 0
    if not os.path.isdir(args.output):
        raise ShgridError(f"{args.output}: output folder does not exist; create it first (several scenes "
                          "bake into one folder, one SCENE_NAME.exr each)")
    failed = []
    for path in args.scene:
        stem = os.path.splitext(os.path.basename(path))[0]
        try:
            bake_one(args, path, os.path.join(args.output, stem + ".exr"))
        except ShgridError as e:
            print(f"shgrid: error: {' '.join(str(e).split())}", file=sys.stderr)
            failed.append(path)
    if failed:
        raise ShgridError(f"{len(failed)} of {len(args.scene)} scenes failed ({', '.join(failed)}); the others "
                          "were baked")
    return 0


def add_bake(sub) -> None:
    """Register ``shgrid bake``."""
    bk = sub.add_parser(
        "bake",
        help="bake a probe volume for a level",
        description="Trace a radiance cube map at every probe of the scene's grid, with direct light from "
        "lights, emissive surfaces and the sky, and inter-reflections until converged; write the volume "
        "(CONVENTIONS §6) with its validity and indirect. layer. Settings default to the scene's [bake].",
    )
    bk.add_argument("scene", metavar="SCENE", nargs="+",
                    help="a scene .toml or a glTF .gltf/.glb; several bake into the folder -o names")
    bk.add_argument("-o", "--output", required=True, metavar="VOLUME",
                    help="VOLUME.exr (or .npz); a folder (OUTDIR/) for several scenes")
    size = bk.add_mutually_exclusive_group()
    size.add_argument("--dims", type=int, nargs=3, metavar=("NX", "NY", "NZ"), help="probes per axis over the grid box")
    size.add_argument("--spacing", type=float, metavar="D", help="probe spacing in metres over the grid box")
    from ..scene.bake_settings import BakeSettings

    d = BakeSettings()  # the defaults of a scene without [bake]
    bk.add_argument("--face-size", type=int, metavar="S", help=f"cube-map face size (default {d.face_size})")
    bk.add_argument("--bounces", metavar="N|auto", help=f"surface reflections (default {d.bounces})")
    bk.add_argument("--texel-samples", type=int, metavar="K", help=f"K x K stratified rays per texel (default {d.texel_samples})")
    bk.add_argument("--light-samples", type=int, metavar="N", help=f"emitter and sky samples per hit (default {d.light_samples})")
    bk.add_argument("--seed", type=int, metavar="N", help=f"seed of every random choice (default {d.seed})")
    bk.add_argument("--backface-threshold", type=float, metavar="F",
                    help=f"probes seeing more back faces than this fraction are invalid (default {d.backface_threshold})")
    bk.add_argument("--no-relocate", dest="relocate", action="store_const", const=False, default=None,
                    help="leave every probe on its grid point (default: probes inside geometry or against a "
                         "surface are moved within their cell; [bake] relocate)")
    bk.add_argument("--brick", type=int, metavar="P", help="probes per brick (default: by memory)")
    bk.add_argument("--save-cubemaps", metavar="DIR", help="write probes' radiance cube maps (OpenEXR) here")
    bk.add_argument("--probe", type=int, nargs=3, action="append", metavar=("I", "J", "K"),
                    help="with --save-cubemaps: only this probe (repeatable; default all)")
    bk.add_argument("--half", action="store_true", help="store half floats in the .exr")
    bk.add_argument("--resume", action="store_true",
                    help="continue an interrupted bake from its checkpoint (VOLUME.checkpoint/)")
    bk.add_argument("--keep-checkpoint", action="store_true", help="keep VOLUME.checkpoint/ after a finished bake")
    bk.add_argument("--reproducible", action="store_true",
                    help="leave timings out of the metadata: the same inputs give the same file bytes")
    bk.add_argument("--dask", metavar="ADDRESS",
                    help="run bricks on a dask.distributed cluster: a scheduler address, or local:N worker processes")
    add_force(bk, help="replace an existing VOLUME, start over even if an interrupted bake's checkpoint exists "
              "(with --resume: continue it), and take over a lock another host holds (docs/durability.md)")
    bk.set_defaults(func=cmd_bake)
