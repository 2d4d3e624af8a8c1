"""A scene on the device: its BVH and the arrays the lighting kernels read (kernels/direct.h).

Shared by the baker (``kernels/capture.cl``) and by queries that trace the scene (exact direct
light and ``leak="trace"``, ``kernels/query_scene.cl``). The scene's materials are packed by
:mod:`shgrid.trace.materials`; their buffers follow the lighting arguments when the kernels
evaluate materials per hit (``MATERIALS=1``).
"""

from __future__ import annotations

import math

import numpy as np

from . import bvh, materials
from ..core import cl, cubemap, sh
from ..core.color import LUMINANCE

# The per-triangle record ``tri_info`` and the light record the kernels read (kernels/direct.h,
# capture.cl, bounce.cl): float offsets, handed to the kernels by layout_defines().
TRI_INFO_FLOATS = 12
WHOLE_EMITTERS_MAX = 16  # emissive triangles kernels/direct.h takes whole (each point loops over them)
TRI_INFO = {"NORMAL": 0, "ALBEDO": 3, "EMISSION": 6, "AREA": 9, "PDF": 10}  # 11: padding
LIGHT_FLOATS = 16
LIGHT = {"KIND": 0, "POSITION": 1, "DIRECTION": 4, "INTENSITY": 7, "COS_INNER": 10, "COS_OUTER": 11}
LIGHT_KINDS = {"point": 0, "spot": 1, "directional": 2}


def layout_defines() -> dict:
    """The tri_info and light layouts as ``-D`` constants (TRI_NORMAL, LIGHT_POSITION, LIGHT_SPOT, ...)."""
    out = {"TRI_INFO_FLOATS": TRI_INFO_FLOATS, "LIGHT_FLOATS": LIGHT_FLOATS}
    out.update({f"TRI_{k}": v for k, v in TRI_INFO.items()})
    out.update({f"LIGHT_{k}": v for k, v in LIGHT.items()})
    out.update({f"LIGHT_{k.upper()}": v for k, v in LIGHT_KINDS.items()})
    return out


SKY_CUBE_SIZE = 64      # face size a lat-long sky is resampled to for lookups in the kernels


def _emitted_power_factor(scene):
    """(M, 3) per material: the emission the sampling pdf weighs triangles by — the emission factor,
    times the emission texture's mean where there is one (None when no material has one)."""
    if not any(m.emission_texture is not None for m in scene.materials):
        return None
    return np.array([np.asarray(m.emission, np.float64) * (m.emission_texture.mean()[:3]
                     if m.emission_texture is not None else 1.0) for m in scene.materials])


def scene_arrays(scene):
    """tri_info (T, TRI_INFO_FLOATS), emissive indices and CDF, lights (L, LIGHT_FLOATS), sky cube, as the
    kernels read them (layouts :data:`TRI_INFO` and :data:`LIGHT`).

    tri_info per triangle: unit normal, albedo, emission, area, pdf per m² of emitter sampling, 0.
    (Albedo and emission are the material's factors; with textures the kernels evaluate the rest.)
    """
    tris = np.ascontiguousarray(scene.triangles.reshape(-1, 9), np.float32)
    t = scene.triangle_count
    info = np.zeros((max(t, 1), TRI_INFO_FLOATS), np.float32)
    n, a, e = TRI_INFO["NORMAL"], TRI_INFO["ALBEDO"], TRI_INFO["EMISSION"]
    if t:
        albedo = np.array([m.albedo for m in scene.materials], np.float32)
        emission = np.array([m.emission for m in scene.materials], np.float32)
        info[:t, n:n + 3] = scene.tri_normals()
        info[:t, a:a + 3] = albedo[scene.tri_material]
        info[:t, e:e + 3] = emission[scene.tri_material]
        info[:t, TRI_INFO["AREA"]] = scene.tri_areas()
    areas = scene.tri_areas() if t else np.zeros(0)
    textured = _emitted_power_factor(scene) if t else None
    emitted = info[:t, e:e + 3] if textured is None else textured[scene.tri_material]
    power = areas * (emitted @ LUMINANCE) if t else np.zeros(0)
    emissive = np.flatnonzero(power > 0).astype(np.int32)
    if emissive.size:
        prob = power[emissive] / power[emissive].sum()
        cdf = np.cumsum(prob)
        cdf[-1] = 1.0
        info[emissive, TRI_INFO["PDF"]] = prob / areas[emissive]  # pdf per m² of the emitter sampling
    else:
        cdf = np.zeros(0)
    lights = np.zeros((max(len(scene.lights), 1), LIGHT_FLOATS), np.float32)
    p, d, s = LIGHT["POSITION"], LIGHT["DIRECTION"], LIGHT["INTENSITY"]
    for i, light in enumerate(scene.lights):
        lights[i, LIGHT["KIND"]] = LIGHT_KINDS[light.type]
        lights[i, p:p + 3] = light.position
        lights[i, d:d + 3] = light.direction
        lights[i, s:s + 3] = light.intensity
        lights[i, LIGHT["COS_INNER"]] = math.cos(math.radians(light.inner_deg))
        lights[i, LIGHT["COS_OUTER"]] = math.cos(math.radians(light.outer_deg))
    sky = scene.sky
    if sky.kind == "constant":
        cube = np.broadcast_to(sky.radiance * sky.intensity, (6, 1, 1, 3))
    elif sky.kind == "cube":
        cube = sky.image * sky.intensity
    else:
        size = min(SKY_CUBE_SIZE, max(1, sky.image.shape[0] // 2))
        cube = cubemap.latlong_to_cube(sky.image, size) * sky.intensity
    cube = np.ascontiguousarray(cube, np.float32)
    return (tris if t else np.zeros((1, 9), np.float32)), info, \
        (emissive if emissive.size else np.zeros(1, np.int32)), int(emissive.size), \
        np.ascontiguousarray(cdf if cdf.size else np.zeros(1), np.float32), lights, len(scene.lights), cube



class SceneLighting:
    """The scene's tracer and lighting arrays, held on the device for the object's lifetime.

    Attributes
    ----------
    tracer : shgrid.trace.tracer.Tracer
    materials : shgrid.trace.materials.MaterialTable
        The packed materials (``materials.enabled``: the kernels evaluate them per hit).
    host : list of ndarray
        tris (T, 9), tri_info (T, 12), emissive (E,), emissive_cdf (E,), lights (L, 16), sky cube.
    bufs : list of device buffers, in the order of ``host``.
    n_emissive, n_lights, sky_black : int
    whole : bool
        Whether the emitters can be taken whole (:func:`whole_emitters`).
    """

    def __init__(self, scene):
        from .tracer import Tracer

        self.scene = scene
        self.materials = materials.pack(scene)   # refuses a scene over the texture budget first
        self.tracer = Tracer(scene.triangles, materials=self.materials)
        (tris, info, emissive, self.n_emissive, cdf, lights, self.n_lights, sky) = scene_arrays(scene)
        self.sky_black = int(scene.sky.is_black)
        self.whole = whole_emitters(scene, emissive[:self.n_emissive])
        self.host = [tris, info, emissive, cdf, lights, sky]
        self.bufs = [cl.to_device(a) for a in self.host]

    def defines(self, light_samples: int, whole: bool = False) -> dict:
        """``-D`` constants of kernels/direct.h; ``whole``: take the emitters whole where the scene
        allows it (:func:`whole_emitters`; exact-direct queries), else by MIS (the bake)."""
        return {**bvh.kernel_defines(self.tracer.bvh), **sh.kernel_defines(), **cubemap.kernel_defines(),
                **self.materials.kernel_defines(), **layout_defines(),
                "LIGHT_SAMPLES": int(light_samples), "SKY_SIZE": self.host[5].shape[1],
                "EMITTERS_WHOLE": int(bool(whole) and self.whole)}

    def lighting_args(self) -> list:
        """Kernel arguments of direct_irradiance's scene, in its order (after the BVH), then the
        material buffers (``MAT_PARAMS``; none when the material path is off)."""
        tris, info, emissive, cdf, lights, sky = self.bufs
        return [tris, info, emissive, cdf, np.int32(self.n_emissive), lights, np.int32(self.n_lights),
                sky, np.int32(self.sky_black), *self.tracer.material_args()]

    def bvh_args(self) -> list:
        """The BVH's buffers (nodes, blocks, block_tri), the kernels' first scene arguments."""
        return list(self.tracer.device_buffers())


def whole_emitters(scene, emissive) -> bool:
    """Whether ``kernels/direct.h`` can take the scene's emitters whole (``EMITTERS_WHOLE``): at most
    :data:`WHOLE_EMITTERS_MAX` emissive triangles, each of uniform, front-only radiance with no
    holes (:func:`shgrid.trace.materials.uniform_emitter`)."""
    emissive = np.asarray(emissive)
    if not 0 < emissive.size <= WHOLE_EMITTERS_MAX:
        return False
    mats = np.asarray(scene.tri_material)[emissive]
    color = scene.tri_color
    for k in np.unique(mats):
        faded = color is not None and bool((np.asarray(color)[emissive[mats == k], :, 3] < 1.0).any())
        if not materials.uniform_emitter(scene.materials[k], faded):
            return False
    return True


_CACHE: dict = {}


def scene_lighting(scene) -> SceneLighting:
    """The SceneLighting of a scene, built once per scene content (hash) in this process."""
    key = scene.content_hash or id(scene)
    if key not in _CACHE:
        if len(_CACHE) > 4:
            _CACHE.clear()
        _CACHE[key] = SceneLighting(scene)
    return _CACHE[key]
