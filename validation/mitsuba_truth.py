"""Converged path-traced irradiance at points of a shgrid scene, computed with Mitsuba 3.

The independent reference of issue 4 ("accuracy against an independent path tracer"): a shgrid
:class:`~shgrid.scene.Scene` is turned into a Mitsuba 3 scene, and the irradiance
E(p, n) = ∫ L(ω) max(0, n·ω) dω (CONVENTIONS §1) is estimated at given points and normals by
Mitsuba's own path tracer (``path`` integrator: next-event estimation for every emitter, multiple
importance sampling, Russian roulette, unbounded depth). Not part of the test suite or CI.

How E is measured
-----------------
At each query point p a tiny one-sided square of albedo 1 (half-size ``h``, 1e-4 of the scene's
diagonal) is placed facing n, and a ray is shot at it from p + h·n. A Lambertian surface of
albedo 1 sends back Lo = E/π, so E = π·Lo, and Mitsuba's path tracer computes Lo with everything
it has: emitter sampling of area lights, the sky and the delta lights (point, spot, directional),
BSDF sampling, MIS. The squares cover ~1e-8 of the scene's area and change nothing measurable.
Samples are drawn in passes over all unfinished points at once (one Dr.Jit launch per pass) until
the standard error of the luminance is below ``target`` of its value (or ``max_spp`` is reached).

Radiance cube maps (for the "ideal" figures of ``score.py``) come from the same integrator on the
scene without squares: per texel of a face-size-S cube map in shgrid's OpenEXR orientation
(:func:`shgrid.core.cubemap.texel_directions`), ``spp`` rays jittered inside the texel, then
:func:`shgrid.projection.project`. Delta lights, which no ray can hit, are added to the coefficients
analytically, L_lm += E⊥·Y_lm(l), with a shadow ray, as the bake does (issue 4).

Conversion to Mitsuba (what differs, and what this module does about it)
------------------------------------------------------------------------
- Triangles: one PLY mesh per material, written to a temporary folder, ``face_normals = true``
  (flat shading). Mitsuba's geometric normal is (v1 − v0) × (v2 − v0), shgrid's front side.
- Surfaces: ``diffuse`` BSDF without ``twosided``: Mitsuba's diffuse BSDF is black from the back
  (it returns 0 unless both directions lie above the shading normal), so a back face reflects
  nothing, and an ``area`` emitter only emits from the front: back faces are black, as in shgrid.
  Per-hit materials (textures, vertex colours, MASK/BLEND, double-sided) are converted by
  ``mitsuba_materials.py``, which says how and refuses what it cannot express. The ray queries
  (:meth:`Truth.first_hits`, :meth:`Truth.visible`) pass alpha holes and do not count the back of
  a double-sided surface as a back face.
- Point lights: ``point``, intensity in W/sr, the same unit.
- Directional lights: ``directional``, ``direction`` is the direction of travel and ``irradiance``
  W/m² on a surface facing the light, as in shgrid.
- Spot lights: Mitsuba's ``spot`` falls off *linearly in angle* from ``beam_width`` to
  ``cutoff_angle``, shgrid's (glTF KHR_lights_punctual) as clamp((cosθ − cos outer)/(cos inner −
  cos outer), 0, 1)². Here ``cutoff_angle = beam_width = outer`` (no linear ramp) and shgrid's
  profile is a 1024² ``texture`` projected by the spot (texel u, v ↔ tanθ / tan(outer)), so the
  emitted intensity is shgrid's to within the bilinear lookup. Cones of 89.5° or more cannot be
  projected that way and are refused.
- Constant sky: ``constant`` emitter, radiance × intensity.
- Lat-long env map: Mitsuba's ``envmap`` has the same orientation as CONVENTIONS §4 (top row +Y,
  centre column +Z, u = 0.25 toward +X) and texel centres across, but its rows sit on the poles
  (row r at θ = π·r/(H − 1)), where shgrid's are texel centres (θ = π·(r + ½)/H). The map is
  resampled at Mitsuba's rows (linear in latitude), H + 1 rows. Cube-map skies (Mitsuba has
  none) are resampled to a 4S × (2S + 1) lat-long map, nearest texel.

Requirements: ``pip install mitsuba`` (or ``pip install -e '.[validation]'``) and a JIT variant:
``llvm_ad_rgb`` needs an LLVM ≥ 16 shared library (Debian: ``apt-get install libllvm19``; found by
itself in the usual places, or named by ``DRJIT_LIBLLVM_PATH``; LLVM 15 fails to compile Dr.Jit's
kernels), ``cuda_ad_rgb`` an NVIDIA GPU. The scalar variants cannot run the batched estimators.

Command line::

    python validation/mitsuba_truth.py SCENE.toml --points 300 --seed 1 -o truth.npz

writes ``positions`` (N, 3), ``normals`` (N, 3), ``E`` (N, 3) irradiance in W/m², ``stderr``
(N, 3) its standard error, ``spp`` (N,) samples taken and ``settings`` (a JSON string).
"""

from __future__ import annotations

import argparse
import glob
import json
import math
import os
import re
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.dirname(HERE))  # run from a checkout without installing

from mitsuba_materials import ShapeInfo, material_shape, rgb, write_ply  # noqa: E402

from shgrid.core import sh  # noqa: E402
from shgrid.core.cubemap import direction_to_texel, face_axes, texel_solid_angles  # noqa: E402
from shgrid.core.errors import ShgridError  # noqa: E402
from shgrid.scene import load_scene  # noqa: E402
from shgrid.scene.hashing import content_hash  # noqa: E402

DEFAULT_VARIANT = "llvm_ad_rgb"
LUMA = np.array([0.2126, 0.7152, 0.0722])  # Rec. 709 luminance weights
# Where Debian and the LLVM apt repository put libLLVM; newest first.
LLVM_GLOBS = (
    "/usr/lib/x86_64-linux-gnu/libLLVM.so.*",
    "/usr/lib/x86_64-linux-gnu/libLLVM-*.so*",
    "/usr/lib/llvm-*/lib/libLLVM.so*",
    "/usr/lib/llvm-*/lib/libLLVM-*.so*",
    "/usr/lib/aarch64-linux-gnu/libLLVM*.so*",
    "/usr/local/lib/libLLVM*.so*",
)
MIN_LLVM = 16  # LLVM 15 aborts on Dr.Jit 1.5's kernels ("Cannot select: fmaximum")
DISK_FRACTION = 1e-4  # half-size of the measuring squares, as a fraction of the scene diagonal
WAVEFRONT = 1 << 22  # rays per Dr.Jit launch: bounded memory, still wide enough for 2-16 cores
SPOT_TEXTURE = 1024  # texels across the texture that carries shgrid's spot profile
MAX_SPOT_DEG = 89.5  # the spot texture maps tanθ / tan(outer): no cone of 90° or more
SKY_CUBE_SCALE = 4  # lat-long width per cube face size when a cube-map sky is resampled
MAX_HOLES = 256  # alpha holes a query ray may pass through in a row

_mi = None
_dr = None


# --- Mitsuba set-up ---------------------------------------------------------------------------


def _llvm_version(path: str) -> int:
    m = re.search(r"libLLVM[-.](?:so\.)?(\d+)", os.path.basename(path))
    return int(m.group(1)) if m else 0


def find_libllvm() -> str | None:
    """The newest libLLVM (≥ 16) on this machine, or None."""
    found = {os.path.realpath(p) for g in LLVM_GLOBS for p in glob.glob(g)}
    good = sorted((p for p in found if _llvm_version(p) >= MIN_LLVM), key=_llvm_version, reverse=True)
    return good[0] if good else None


def init_mitsuba(variant: str = DEFAULT_VARIANT, threads: int | None = None):
    """Import Mitsuba 3 and Dr.Jit and select a JIT variant; returns (mi, dr).

    ``threads`` caps Dr.Jit's LLVM thread pool (default: all cores).
    """
    global _mi, _dr
    if _mi is not None:
        if _mi.variant() != variant:
            raise ShgridError(f"Mitsuba already runs variant {_mi.variant()}, cannot switch to {variant}")
        return _mi, _dr
    if not variant.startswith(("llvm_", "cuda_")):
        raise ShgridError(f"variant {variant!r} is not a JIT variant: use llvm_ad_rgb (CPU) or cuda_ad_rgb (GPU)")
    if variant.startswith("llvm_") and not os.environ.get("DRJIT_LIBLLVM_PATH"):
        path = find_libllvm()
        if path:
            os.environ["DRJIT_LIBLLVM_PATH"] = path
    try:
        import drjit as dr
        import mitsuba as mi
    except ImportError:
        raise ShgridError("Mitsuba 3 is not installed: pip install mitsuba (or pip install -e '.[validation]')") from None
    try:
        mi.set_variant(variant)
        dr.zeros(mi.Float, 1)  # starts the backend now, so that a missing LLVM fails here
    except Exception as e:  # noqa: BLE001 -- Mitsuba raises ImportError/RuntimeError with its own text
        hint = ""
        if variant.startswith("llvm_"):
            hint = (f" (DRJIT_LIBLLVM_PATH={os.environ.get('DRJIT_LIBLLVM_PATH', '')!r}; "
                    f"install LLVM ≥ {MIN_LLVM}: apt-get install libllvm19, or set DRJIT_LIBLLVM_PATH)")
        raise ShgridError(f"cannot start Mitsuba variant {variant}: {str(e).splitlines()[0]}{hint}") from None
    if threads:
        dr.set_thread_count(int(threads))
    _mi, _dr = mi, dr
    return mi, dr


# --- scene conversion -------------------------------------------------------------------------


def spot_profile_texture(inner_deg: float, outer_deg: float, size: int = SPOT_TEXTURE) -> np.ndarray:
    """shgrid's spot profile as the texture Mitsuba's ``spot`` projects, (size, size, 3) float32.

    Mitsuba looks the texture up at u, v = ½ + ½·(x, y)/(z·tan cutoff) of the local direction
    (x, y, z); with ``cutoff_angle = outer`` the radius r = |(u, v) − ½|·2 = tanθ / tan(outer).
    """
    c = (np.arange(size) + 0.5) / size * 2.0 - 1.0
    r = np.hypot(c[None, :], c[:, None])
    theta = np.arctan(r * math.tan(math.radians(outer_deg)))
    ci, co = math.cos(math.radians(inner_deg)), math.cos(math.radians(outer_deg))
    t = np.clip((np.cos(theta) - co) / max(ci - co, 1e-12), 0.0, 1.0) ** 2
    return np.repeat((t * (r <= 1.0)).astype(np.float32)[..., None], 3, axis=-1)


def _perpendicular(d: np.ndarray) -> np.ndarray:
    a = np.array([0.0, 1.0, 0.0]) if abs(d[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    p = np.cross(d, a)
    return p / np.linalg.norm(p)


def latlong_for_mitsuba(image: np.ndarray) -> np.ndarray:
    """Resample a CONVENTIONS §4 lat-long map (H, W, 3) to Mitsuba's ``envmap`` rows, (H+1, W, 3).

    Same orientation and columns; Mitsuba's row r' lies at θ = π·r'/H (poles on the first and last
    rows), shgrid's row r at θ = π·(r + ½)/H: linear interpolation in θ, clamped at the poles.
    """
    img = np.asarray(image, np.float32)
    h = img.shape[0]
    y = np.arange(h + 1, dtype=np.float64) - 0.5  # θ·H/π − ½ at Mitsuba's rows
    y0 = np.clip(np.floor(y), 0, h - 1).astype(int)
    y1 = np.clip(y0 + 1, 0, h - 1)
    w = np.clip(y - y0, 0.0, 1.0)[:, None, None]
    return ((1 - w) * img[y0] + w * img[y1]).astype(np.float32)


def cube_for_mitsuba(cube: np.ndarray) -> np.ndarray:
    """A CONVENTIONS §3 cube map (6, S, S, 3) as a Mitsuba ``envmap`` lat-long image, nearest texel."""
    s = cube.shape[1]
    w, h = SKY_CUBE_SCALE * s, (SKY_CUBE_SCALE * s) // 2 + 1
    theta = np.pi * np.arange(h) / (h - 1)
    phi = 2.0 * np.pi * (np.arange(w) + 0.5) / w
    st = np.sin(theta)[:, None]
    d = np.stack([np.sin(phi)[None, :] * st, np.broadcast_to(np.cos(theta)[:, None], (h, w)),
                  -np.cos(phi)[None, :] * st], axis=-1)
    f, r, c = direction_to_texel(d, s)
    return np.asarray(cube, np.float32)[f, r, c]


def scene_dict(scene, workdir: str, disks: np.ndarray | None = None, infos: dict | None = None) -> dict:
    """A Mitsuba ``load_dict`` dictionary for a shgrid Scene (PLY files go to ``workdir``).

    Materials are converted by :func:`mitsuba_materials.material_shape` (textures, vertex colours,
    alpha, sidedness). ``disks``: optional (D, 3, 3) extra triangles of a white (albedo 1)
    one-sided diffuse mesh — the measuring squares of :meth:`Truth.irradiance`. ``infos``: a dict
    filled with each material shape's :class:`mitsuba_materials.ShapeInfo`, by shape key.
    """
    mi = _mi
    d = {"type": "scene"}
    for m in range(len(scene.materials)):
        shape, info = material_shape(mi, scene, m, workdir)
        if shape is not None:
            d[f"material{m}"] = shape
            if infos is not None:
                infos[f"material{m}"] = info
    if disks is not None and len(disks):
        path = os.path.join(workdir, "disks.ply")
        write_ply(path, disks)
        d["disks"] = {"type": "ply", "filename": path, "face_normals": True,
                      "bsdf": {"type": "diffuse", "reflectance": rgb([1.0, 1.0, 1.0])}}
    for i, light in enumerate(scene.lights):
        key = f"light{i}"
        if light.type == "point":
            d[key] = {"type": "point", "position": [float(x) for x in light.position],
                      "intensity": rgb(light.intensity)}
        elif light.type == "directional":
            d[key] = {"type": "directional", "direction": [float(x) for x in light.direction],
                      "irradiance": rgb(light.intensity)}
        elif light.type == "spot":
            if light.outer_deg >= MAX_SPOT_DEG:
                raise ShgridError(f"light[{i}] ({light.name or 'spot'}): outer_deg = {light.outer_deg:g} is "
                                  f"{MAX_SPOT_DEG}° or more, which Mitsuba's spot cannot project; use a point light")
            pos = np.asarray(light.position, float)
            dirn = np.asarray(light.direction, float)
            bmp = mi.Bitmap(spot_profile_texture(light.inner_deg, light.outer_deg))
            d[key] = {"type": "spot",
                      "to_world": mi.ScalarTransform4f().look_at(origin=pos.tolist(), target=(pos + dirn).tolist(),
                                                                 up=_perpendicular(dirn).tolist()),
                      "cutoff_angle": float(light.outer_deg), "beam_width": float(light.outer_deg),
                      "intensity": rgb(light.intensity),
                      "texture": {"type": "bitmap", "bitmap": bmp, "raw": True,
                                  "filter_type": "bilinear", "wrap_mode": "clamp"}}
        else:
            raise ShgridError(f"light[{i}]: unknown light type {light.type!r}")
    sky = scene.sky
    if not sky.is_black:
        if sky.kind == "constant":
            d["sky"] = {"type": "constant", "radiance": rgb(np.asarray(sky.radiance) * sky.intensity)}
        else:
            img = latlong_for_mitsuba(sky.image) if sky.kind == "latlong" else cube_for_mitsuba(sky.image)
            d["sky"] = {"type": "envmap", "bitmap": mi.Bitmap(np.ascontiguousarray(img, np.float32)),
                        "scale": float(sky.intensity)}
    return d


# --- estimators -------------------------------------------------------------------------------


def fibonacci_sphere(count: int) -> np.ndarray:
    """``count`` nearly uniform unit directions (spherical Fibonacci), (count, 3) float64."""
    i = np.arange(count) + 0.5
    z = 1.0 - 2.0 * i / count
    phi = np.pi * (3.0 - math.sqrt(5.0)) * i
    r = np.sqrt(1.0 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=-1)


def random_rotations(rng, count: int) -> np.ndarray:
    """(count, 3, 3) uniformly random rotation matrices (QR of Gaussian matrices)."""
    q, r = np.linalg.qr(rng.standard_normal((count, 3, 3)))
    q *= np.sign(np.diagonal(r, axis1=1, axis2=2))[:, None, :]
    det = np.linalg.det(q)
    q[:, :, 0] *= det[:, None]
    return q


def random_directions(rng, count: int) -> np.ndarray:
    """(count, 3) uniform unit vectors."""
    v = rng.standard_normal((count, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def disk_triangles(points: np.ndarray, normals: np.ndarray, half: float) -> np.ndarray:
    """Two triangles per point: a square of half-size ``half`` centred on it, front side = normal."""
    n = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    a = np.where(np.abs(n[:, 1:2]) < 0.9, [[0.0, 1.0, 0.0]], [[1.0, 0.0, 0.0]])
    t = np.cross(a, n)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    b = np.cross(n, t)  # (t, b, n) right-handed: t × b = n, so (c0, c1, c2) winds toward +n
    t, b = t * half, b * half
    c = [points - t - b, points + t - b, points + t + b, points - t + b]
    tri = np.stack([np.stack([c[0], c[1], c[2]], 1), np.stack([c[0], c[2], c[3]], 1)], 1)
    return tri.reshape(-1, 3, 3).astype(np.float32)


class Truth:
    """Mitsuba 3 estimators over one shgrid scene.

    Parameters
    ----------
    scene : shgrid.scene.Scene or path
    variant : str
        A JIT variant, ``llvm_ad_rgb`` (CPU) or ``cuda_ad_rgb``.
    threads : int, optional
        Dr.Jit's LLVM threads (default all cores).
    max_depth, rr_depth : int
        The ``path`` integrator's settings: -1 = unbounded, Russian roulette from depth 5.
    """

    def __init__(self, scene, variant: str = DEFAULT_VARIANT, threads: int | None = None,
                 max_depth: int = -1, rr_depth: int = 5):
        self.scene = load_scene(scene) if isinstance(scene, (str, os.PathLike)) else scene
        self.mi, self.dr = init_mitsuba(variant, threads)
        self.variant = variant
        self.max_depth, self.rr_depth = int(max_depth), int(rr_depth)
        self.integrator = self.mi.load_dict({"type": "path", "max_depth": self.max_depth,
                                             "rr_depth": self.rr_depth})
        lo, hi = (np.asarray(b, float) for b in self.scene.bounds)
        self.diagonal = float(np.linalg.norm(hi - lo))
        infos = {}
        self.mi_scene = self._load(infos=infos)
        # Per Mitsuba shape (by the id its ShapePtr carries in Dr.Jit's registry): double-sided, holes.
        ids = {int(self.dr.reinterpret_array(self.mi.UInt32, self.mi.ShapePtr(sh_))[0]): sh_.id()
               for sh_ in self.mi_scene.shapes()}
        size = max(ids, default=0) + 1
        self._twosided = np.zeros(size, bool)
        self._holes = np.zeros(size, bool)
        for i, key in ids.items():
            info = infos.get(key, ShapeInfo())
            self._twosided[i], self._holes[i] = info.double_sided, info.holes
        self._hole_draws = 0  # how many ray batches drew BLEND coverage so far (seeds the next)

    def _load(self, disks=None, infos=None):
        with tempfile.TemporaryDirectory(prefix="shgrid-mitsuba-") as tmp:
            return self.mi.load_dict(scene_dict(self.scene, tmp, disks, infos))

    # rays --------------------------------------------------------------------------------

    def _vec(self, cls, a):
        a = np.ascontiguousarray(a, np.float32)
        return cls(a[:, 0], a[:, 1], a[:, 2])

    def first_hits(self, origins, directions):
        """Closest hits of rays (the scene without measuring squares), through alpha holes.

        A hit on a masked shape counts when a uniform draw is below its opacity there (MASK: 0 or
        1; BLEND: alpha, drawn from a generator seeded by the call's rank); otherwise the ray goes
        on from the hit.

        Returns
        -------
        t : ndarray (R,) float64, inf on a miss
        back : ndarray (R,) bool, the ray hit a back face (geometric normal · direction > 0) of
            a one-sided surface
        """
        mi, dr = self.mi, self.dr
        origins = np.asarray(origins, np.float64)
        directions = np.asarray(directions, np.float64)
        out_t = np.full(len(origins), np.inf)
        out_b = np.zeros(len(origins), bool)
        holes = self._holes.any()
        rng = np.random.default_rng([0xa1fa, self._hole_draws]) if holes else None
        self._hole_draws += 1
        for s in range(0, len(origins), WAVEFRONT):
            lanes = np.arange(s, min(s + WAVEFRONT, len(origins)))
            o, dd = origins[lanes], directions[lanes]
            walked = np.zeros(len(lanes))
            for _ in range(MAX_HOLES):
                ray = mi.Ray3f(self._vec(mi.Point3f, o), self._vec(mi.Vector3f, dd))
                si = self.mi_scene.ray_intersect(ray)
                valid = si.is_valid()
                t = dr.select(valid, si.t, dr.inf)
                facing_away = valid & (dr.dot(si.n, ray.d) > 0)
                shape = dr.reinterpret_array(mi.UInt32, si.shape)
                dr.eval(t, facing_away, shape)
                t, shape = np.array(t, np.float64), np.array(shape, np.int64)
                hit = np.isfinite(t)
                through = np.zeros(len(lanes), bool)
                if holes and (hit & self._holes[shape]).any():
                    clear = si.bsdf().eval_null_transmission(si, valid)
                    dr.eval(clear)
                    clear = np.array(clear, np.float64)[0]
                    through = hit & self._holes[shape] & (rng.random(len(lanes)) < clear)
                stop = ~through
                out_t[lanes[stop]] = np.where(hit[stop], walked[stop] + t[stop], np.inf)
                out_b[lanes[stop]] = np.array(facing_away, bool)[stop] & ~self._twosided[shape[stop]]
                if not through.any():
                    break
                nxt = si.spawn_ray(ray.d)
                dr.eval(nxt.o)
                o = np.array(nxt.o, np.float64).T[through]
                walked = walked[through] + t[through]
                dd, lanes = dd[through], lanes[through]
            else:
                raise ShgridError(f"a ray passed {MAX_HOLES} alpha holes in a row; the scene's masks are too deep")
        return out_t, out_b

    def visible(self, origins, directions, distances):
        """True where the segment from each origin along its direction is unblocked up to distance
        (through alpha holes, as :meth:`first_hits`)."""
        mi, dr = self.mi, self.dr
        dist_all = np.asarray(distances, np.float64)
        if self._holes.any():
            t, _ = self.first_hits(origins, directions)
            return ~(t < np.where(np.isfinite(dist_all), dist_all * (1 - 1e-4), np.inf))
        res = []
        for s in range(0, len(origins), WAVEFRONT):
            ray = mi.Ray3f(self._vec(mi.Point3f, origins[s:s + WAVEFRONT]),
                           self._vec(mi.Vector3f, directions[s:s + WAVEFRONT]))
            dist = dist_all[s:s + WAVEFRONT]
            ray.maxt = mi.Float(np.where(np.isfinite(dist), dist * (1 - 1e-4), np.inf).astype(np.float32))
            blocked = self.mi_scene.ray_test(ray)
            dr.eval(blocked)
            res.append(~np.array(blocked, bool))
        return np.concatenate(res) if res else np.zeros(0, bool)

    def _radiance(self, mscene, origins, directions, seed) -> np.ndarray:
        """Radiance arriving at each origin from its direction, one path each, (R, 3) float64.

        ``seed``: a tuple of ints naming this launch; each wavefront gets its own 32-bit seed.
        """
        mi, dr = self.mi, self.dr
        out = np.empty((len(origins), 3))
        for k, s in enumerate(range(0, len(origins), WAVEFRONT)):
            o, d = origins[s:s + WAVEFRONT], directions[s:s + WAVEFRONT]
            sampler = mi.load_dict({"type": "independent"})
            sampler.seed(int(np.random.SeedSequence([*seed, k]).generate_state(1)[0]), len(o))
            ray = mi.RayDifferential3f(mi.Ray3f(self._vec(mi.Point3f, o), self._vec(mi.Vector3f, d)))
            L, _, _ = self.integrator.sample(mscene, sampler, ray, None, True)
            dr.eval(L)
            out[s:s + len(o)] = np.array(L, np.float64).T
        return out

    # delta lights --------------------------------------------------------------------------

    def delta_lights(self, points):
        """What each point, spot and directional light sends to each point, with shadow rays.

        Returns
        -------
        list of (directions (P, 3), irradiance (P, 3)): unit direction toward the light and the
        irradiance E⊥ on a surface facing it (0 where shadowed), one entry per light.
        """
        p = np.asarray(points, np.float64)
        out = []
        for light in self.scene.lights:
            if light.type == "directional":
                l = np.broadcast_to(-np.asarray(light.direction, float), p.shape).copy()
                dist = np.full(len(p), np.inf)
                e = np.broadcast_to(np.asarray(light.intensity, float), p.shape).copy()
            else:
                v = np.asarray(light.position, float) - p
                dist = np.linalg.norm(v, axis=1)
                l = v / np.maximum(dist, 1e-30)[:, None]
                att = light.spot_attenuation(-(l @ np.asarray(light.direction, float))) if light.type == "spot" \
                    else np.ones(len(p))
                e = np.asarray(light.intensity, float)[None, :] * (att / np.maximum(dist, 1e-30) ** 2)[:, None]
            vis = self.visible(p, l, dist)
            out.append((l, e * vis[:, None]))
        return out

    # irradiance at points ------------------------------------------------------------------

    def irradiance(self, points, normals, target: float = 0.01, spp_pass: int = 256, min_spp: int = 1024,
                   max_spp: int = 1 << 18, seed: int = 0, log=None):
        """Converged irradiance E(p, n), W/m², with its standard error.

        Parameters
        ----------
        points, normals : array_like, shape (N, 3)
            Query points (metres, in open space) and normals (normalised here).
        target : float
            Stop a point once the standard error of its luminance is at most ``target`` × its value.
        spp_pass, min_spp, max_spp : int
            Samples per point per launch; at least / at most this many per point.
        seed : int
        log : callable(str), optional
            Progress lines.

        Returns
        -------
        E, stderr : ndarray (N, 3) float64
        spp : ndarray (N,) int64
        """
        p = np.asarray(points, np.float64)
        n = np.asarray(normals, np.float64)
        n = n / np.linalg.norm(n, axis=1, keepdims=True)
        half = DISK_FRACTION * self.diagonal
        mscene = self._load(disk_triangles(p, n, half))
        count = len(p)
        s1 = np.zeros((count, 3))
        s2 = np.zeros((count, 3))
        spp = np.zeros(count, np.int64)
        active = np.arange(count)
        t0 = last = time.time()
        npass = 0
        while len(active):
            reps = spp_pass
            o = np.repeat(p[active] + 2.0 * half * n[active], reps, axis=0)
            d = np.repeat(-n[active], reps, axis=0)
            L = self._radiance(mscene, o, d, (int(seed), 1, npass)) * np.pi
            bad = ~np.isfinite(L).all(axis=1)
            if bad.any():
                L[bad] = 0.0
            L = L.reshape(len(active), reps, 3)
            s1[active] += L.sum(axis=1)
            s2[active] += (L * L).sum(axis=1)
            spp[active] += reps
            npass += 1
            mean = s1[active] / spp[active, None]
            var = np.maximum(s2[active] / spp[active, None] - mean ** 2, 0.0) / np.maximum(spp[active, None] - 1, 1)
            y = mean @ LUMA
            se_y = np.sqrt(var @ (LUMA ** 2))  # channels' errors taken as independent (a bound would add them)
            done = (spp[active] >= max_spp) | ((spp[active] >= min_spp) & (se_y <= target * np.abs(y)))
            active = active[~done]
            if log and (time.time() - last > 10 or not len(active)):
                last = time.time()
                log(f"pass {npass}: {count - len(active)}/{count} points converged, "
                    f"{int(spp.sum()):,} paths, {last - t0:.1f} s")
        mean = s1 / spp[:, None]
        var = np.maximum(s2 / spp[:, None] - mean ** 2, 0.0) / np.maximum(spp[:, None] - 1, 1)
        return mean, np.sqrt(var), spp

    # cube maps and SH at probes ------------------------------------------------------------

    def probe_coefficients(self, positions, face_size: int = 32, spp: int = 4, seed: int = 0, log=None):
        """Order-2 SH of the converged radiance at probes, from Mitsuba's own cube maps.

        Per texel of a face-size-S cube map (CONVENTIONS §3 orientation), ``spp`` paths jittered
        uniformly inside the texel; the mean is the texel's radiance; :func:`shgrid.projection.project` gives
        the coefficients; delta lights are added analytically (L_lm += E⊥·Y_lm(l)).

        Returns
        -------
        coeffs : ndarray (P, 9, 3) float64
            Raw radiance projections L_lm.
        backface : ndarray (P,) float64
            Solid-angle fraction of texel-centre rays that hit a back face.
        """
        import shgrid

        pos = np.asarray(positions, np.float64).reshape(-1, 3)
        S = int(face_size)
        axes = face_axes("openexr")
        texels = 6 * S * S
        omega = texel_solid_angles(S).reshape(-1) / (4.0 * np.pi)
        ff, rr, cc = np.meshgrid(np.arange(6), np.arange(S), np.arange(S), indexing="ij")
        ff, rr, cc = ff.reshape(-1), rr.reshape(-1), cc.reshape(-1)
        centre = axes[ff, 0] + ((2 * rr + 1.0) / S - 1)[:, None] * axes[ff, 1] + ((2 * cc + 1.0) / S - 1)[:, None] * axes[ff, 2]
        centre /= np.linalg.norm(centre, axis=1, keepdims=True)
        rng = np.random.default_rng([int(seed), 0x5eed])
        chunk = max(1, WAVEFRONT // (texels * spp))
        coeffs = np.empty((len(pos), 9, 3))
        backface = np.empty(len(pos))
        t0 = last = time.time()
        for c0 in range(0, len(pos), chunk):
            pc = pos[c0:c0 + chunk]
            m = len(pc)
            # jittered texel directions: (m, texels, spp)
            ju = rng.random((m, texels, spp))
            jv = rng.random((m, texels, spp))
            a_r = (2.0 * (rr[None, :, None] + ju) / S - 1.0)[..., None]
            a_c = (2.0 * (cc[None, :, None] + jv) / S - 1.0)[..., None]
            d = axes[ff, 0][None, :, None] + a_r * axes[ff, 1][None, :, None] + a_c * axes[ff, 2][None, :, None]
            d /= np.linalg.norm(d, axis=-1, keepdims=True)
            o = np.broadcast_to(pc[:, None, None, :], d.shape).reshape(-1, 3)
            L = self._radiance(self.mi_scene, o, d.reshape(-1, 3), (int(seed), 2, c0))
            bad = ~np.isfinite(L).all(axis=1)
            L[bad] = 0.0
            cube = L.reshape(m, texels, spp, 3).mean(axis=2).reshape(m, 6, S, S, 3)
            coeffs[c0:c0 + m] = np.asarray(shgrid.project(cube.astype(np.float32)), np.float64)
            _, back = self.first_hits(np.repeat(pc, texels, axis=0), np.tile(centre, (m, 1)))
            backface[c0:c0 + m] = (back.reshape(m, texels) * omega[None, :]).sum(axis=1)
            if log and (time.time() - last > 10 or c0 + m == len(pos)):
                last = time.time()
                log(f"probes {c0 + m}/{len(pos)}, {last - t0:.1f} s")
        for l, e in self.delta_lights(pos):
            coeffs += e[:, None, :] * sh.basis(l)[:, :, None]
        return coeffs, backface


# --- random query points ----------------------------------------------------------------------


def sample_points(truth: Truth, count: int, seed: int, box=None, min_distance: float | None = None,
                  rays: int = 128, max_candidates: int = 1 << 20):
    """Random query points in open space and random unit normals.

    Points are uniform in ``box`` (default the scene's grid box); a candidate is kept when none of
    ``rays`` directions (a randomly rotated Fibonacci sphere) hits a back face (so it is not inside
    geometry) and none hits a surface closer than ``min_distance`` (default a tenth of the smallest
    probe spacing). The nearest-surface test is by rays, so a point may lie a little closer than
    ``min_distance`` to an edge or corner.

    Returns
    -------
    positions, normals : ndarray (count, 3) float64
    stats : dict (candidates tried, rejected inside / too close)
    """
    lo, hi = (np.asarray(b, float) for b in (box if box is not None else
                                              (truth.scene.grid.bounds_min, truth.scene.grid.bounds_max)))
    if min_distance is None:
        spacing = truth.scene.grid.spacing
        spacing = spacing[spacing > 0]
        min_distance = 0.1 * float(spacing.min()) if spacing.size else 0.01 * truth.diagonal
    rng = np.random.default_rng([int(seed), 0xb0c5])
    fib = fibonacci_sphere(rays)
    kept = []
    tried = inside = close = 0
    while sum(len(k) for k in kept) < count:
        if tried >= max_candidates:
            raise ShgridError(f"only {sum(len(k) for k in kept)} of {count} points found in open space after "
                              f"{tried} candidates in box {lo.tolist()}..{hi.tolist()}: check the box and --min-distance")
        batch = max(64, 2 * (count - sum(len(k) for k in kept)))
        cand = lo + (hi - lo) * rng.random((batch, 3))
        dirs = np.einsum("pij,rj->pri", random_rotations(rng, batch), fib)
        t, back = truth.first_hits(np.repeat(cand, rays, axis=0), dirs.reshape(-1, 3))
        t, back = t.reshape(batch, rays), back.reshape(batch, rays)
        is_inside = back.any(axis=1)
        is_close = ~is_inside & (t.min(axis=1) < min_distance)
        ok = ~is_inside & ~is_close
        tried += batch
        inside += int(is_inside.sum())
        close += int(is_close.sum())
        kept.append(cand[ok])
    pos = np.concatenate(kept)[:count]
    normals = random_directions(rng, count)
    return pos, normals, {"candidates": tried, "rejected_inside": inside, "rejected_close": close,
                          "min_distance": float(min_distance), "box": [lo.tolist(), hi.tolist()]}


# --- command line -----------------------------------------------------------------------------


REPO = os.path.dirname(HERE)


def scene_reference(path: str) -> str:
    """The scene's path as a truth file records it: relative to the repository when inside it."""
    full = os.path.abspath(path)
    rel = os.path.relpath(full, REPO)
    return full if rel.startswith("..") else rel


def resolve_scene(ref: str) -> str:
    """The opposite of :func:`scene_reference`."""
    return ref if os.path.isabs(ref) else os.path.join(REPO, ref)


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description="Converged path-traced irradiance (Mitsuba 3) at random points of a shgrid scene.")
    ap.add_argument("scene", help="scene file (.toml or .gltf/.glb)")
    ap.add_argument("--points", type=int, default=300, help="number of random query points (default 300)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the points, normals and paths (default 0)")
    ap.add_argument("-o", "--output", required=True, help="output .npz")
    ap.add_argument("--box", type=float, nargs=6, metavar=("X0", "Y0", "Z0", "X1", "Y1", "Z1"),
                    help="box of the points (default: the scene's grid box)")
    ap.add_argument("--min-distance", type=float, default=None,
                    help="metres the points keep from surfaces (default a tenth of the smallest probe spacing)")
    ap.add_argument("--target", type=float, default=0.01,
                    help="relative standard error of luminance to stop at (default 0.01)")
    ap.add_argument("--min-spp", type=int, default=1024)
    ap.add_argument("--max-spp", type=int, default=1 << 18)
    ap.add_argument("--spp-pass", type=int, default=256, help="samples per point per launch")
    ap.add_argument("--max-depth", type=int, default=-1, help="path depth (-1 = unbounded, Russian roulette)")
    ap.add_argument("--variant", default=DEFAULT_VARIANT)
    ap.add_argument("--threads", type=int, default=None, help="Dr.Jit threads (default all cores)")
    args = ap.parse_args(argv)
    try:
        t0 = time.time()
        truth = Truth(args.scene, args.variant, args.threads, args.max_depth)
        box = None if args.box is None else (args.box[:3], args.box[3:])
        pos, nrm, stats = sample_points(truth, args.points, args.seed, box, args.min_distance)
        t1 = time.time()
        _log(f"{args.points} points from {stats['candidates']} candidates "
             f"({stats['rejected_inside']} inside geometry, {stats['rejected_close']} closer than "
             f"{stats['min_distance']:.4g} m), {t1 - t0:.1f} s")
        E, se, spp = truth.irradiance(pos, nrm, args.target, args.spp_pass, args.min_spp, args.max_spp,
                                      args.seed, _log)
        t2 = time.time()
        y, sey = E @ LUMA, np.sqrt((se ** 2) @ LUMA ** 2)
        rel = sey / np.maximum(np.abs(y), 1e-30)
        settings = {
            "scene": scene_reference(args.scene), "scene_name": truth.scene.name,
            "content_hash": truth.scene.content_hash, "light_hash": content_hash(truth.scene, bake=False),
            "points": args.points, "seed": args.seed,
            "target": args.target, "min_spp": args.min_spp, "max_spp": args.max_spp, "spp_pass": args.spp_pass,
            "integrator": {"type": "path", "max_depth": args.max_depth, "rr_depth": truth.rr_depth},
            "variant": args.variant, "mitsuba": truth.mi.__version__,
            "libllvm": os.environ.get("DRJIT_LIBLLVM_PATH", ""), "threads": truth.dr.thread_count(),
            "disk_half_size": DISK_FRACTION * truth.diagonal, **stats,
            "timings_s": {"points": round(t1 - t0, 2), "irradiance": round(t2 - t1, 2)},
            "paths": int(spp.sum()), "median_rel_stderr": float(np.median(rel)), "max_rel_stderr": float(rel.max()),
        }
        out = args.output if args.output.endswith(".npz") else args.output + ".npz"
        tmp = out + ".part.npz"
        np.savez(tmp, positions=pos, normals=nrm, E=E, stderr=se, spp=spp, settings=np.array(json.dumps(settings)))
        os.replace(tmp, out)
        _log(f"wrote {out}: {len(pos)} points, {int(spp.sum()):,} paths in {t2 - t1:.1f} s; relative stderr of "
             f"luminance median {100 * np.median(rel):.2f} %, max {100 * rel.max():.2f} %")
        return 0
    except ShgridError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
