"""The content hash of a scene: sha256 over what decides a bake's result, and nothing else.

Covered: triangle vertices (float32), the material index of each triangle, each material's albedo
and emission, its textures (texels, UV set, wrap modes, transform, filter), alpha (factor, mode,
cutoff) and double-sidedness, the triangles' UV sets (when a texture reads them) and vertex
colours, every light, the sky (including the env map's texels), the grid and the bake settings,
each as little-endian bytes behind a tag and a length. Names and file paths are not part of it: a
scene that is moved or renamed keeps its hash.

The record of a material without textures, alpha or double-sidedness, and of a scene without UVs
or vertex colours, is the one shgrid wrote before it read textures: such scenes keep their hashes
(and baked volumes the hash in their metadata). Likewise ``[bake] relocate`` is hashed only when
false: a scene that does not turn it off keeps the hash it had before the setting existed.
"""

from __future__ import annotations

import hashlib
import json

import numpy as np

__all__ = ["content_hash"]


def _arr(a, dtype) -> bytes:
    return np.ascontiguousarray(np.asarray(a, dtype=np.dtype(dtype).newbyteorder("<"))).tobytes()


def _texture_bytes(t) -> bytes:
    sampler = json.dumps({"texcoord": int(t.texcoord), "wrap": list(t.wrap), "nearest": bool(t.nearest)},
                         sort_keys=True).encode()
    return sampler + _arr(t.transform, np.float64) + _arr(t.image.shape, np.int64) + _arr(t.image, np.float32)


def _has_extras(m) -> bool:
    return m.is_textured or m.alpha_mode != "OPAQUE" or m.double_sided


def content_hash(scene, bake: bool = True) -> str:
    """sha256 hex digest of what decides a bake of ``scene`` (not names, not file paths).

    Parameters
    ----------
    scene : shgrid.scene.model.Scene
    bake : bool
        Include the bake settings (default). Without them the digest covers what decides the light
        at a point (geometry, materials, lights, sky, grid): what a path-traced truth depends on, so
        that a changed default bake setting does not make a truth look like another scene's.

    Returns
    -------
    str
        64 hex digits.
    """
    h = hashlib.sha256()

    def put(tag: str, data: bytes):
        h.update(tag.encode() + len(data).to_bytes(8, "little") + data)

    put("shgrid-scene", b"1")
    put("triangles", _arr(scene.triangles, np.float32))
    put("tri_material", _arr(scene.tri_material, np.int32))
    if scene.tri_uv is not None and any(m.is_textured for m in scene.materials):
        put("tri_uv", _arr(scene.tri_uv.shape, np.int64) + _arr(scene.tri_uv, np.float32))
    if scene.tri_color is not None:
        put("tri_color", _arr(scene.tri_color, np.float32))
    for m in scene.materials:
        put("material", _arr(np.concatenate([m.albedo, m.emission]), np.float64))
        if _has_extras(m):
            put("material_alpha_sides", json.dumps(
                {"alpha": float(m.alpha), "alpha_mode": m.alpha_mode, "alpha_cutoff": float(m.alpha_cutoff),
                 "double_sided": bool(m.double_sided)}, sort_keys=True).encode())
            for tag, t in (("albedo_texture", m.albedo_texture), ("emission_texture", m.emission_texture)):
                if t is not None:
                    put(tag, _texture_bytes(t))
    for light in scene.lights:
        put("light", light.type.encode() + _arr(np.concatenate(
            [light.position, light.direction, light.intensity, [light.inner_deg, light.outer_deg]]), np.float64))
    sky = scene.sky
    put("sky", sky.kind.encode() + _arr(np.concatenate([sky.radiance, [sky.intensity]]), np.float64))
    if sky.image is not None:
        put("sky_image", _arr(sky.image.shape, np.int64) + _arr(sky.image, np.float32))
    put("grid", json.dumps(scene.grid.to_dict(), sort_keys=True).encode())
    if bake:
        settings = dict(scene.bake)
        if settings.get("relocate") is True:   # the default: hashed as before the setting existed
            del settings["relocate"]
        put("bake", json.dumps(settings, sort_keys=True).encode())
    return h.hexdigest()
