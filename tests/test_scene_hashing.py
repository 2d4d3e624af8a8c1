"""shgrid.scene.hashing: the content hash follows content, not paths or names; textures, alpha,
sides, UVs and vertex colours are content; scenes without them keep the hash they always had."""

import dataclasses
import hashlib
import json
import shutil

import numpy as np
import pytest

from conftest import GRID, SCENES, WHITE, load_quiet, write_png, write_scene
from shgrid.scene import Material
from shgrid.scene.hashing import content_hash

SAMPLES = sorted(SCENES.glob("*.toml")) + [SCENES / "level.glb"]


def record_before_textures(scene) -> str:
    """The content hash as shgrid wrote it before materials had textures (written out again here,
    independently of shgrid.scene.hashing): volumes baked then carry it in their metadata."""
    h = hashlib.sha256()

    def put(tag, data):
        h.update(tag.encode() + len(data).to_bytes(8, "little") + data)

    def arr(a, dtype):
        return np.ascontiguousarray(np.asarray(a, dtype=np.dtype(dtype).newbyteorder("<"))).tobytes()

    put("shgrid-scene", b"1")
    put("triangles", arr(scene.triangles, np.float32))
    put("tri_material", arr(scene.tri_material, np.int32))
    for m in scene.materials:
        put("material", arr(np.concatenate([m.albedo, m.emission]), np.float64))
    for li in scene.lights:
        put("light", li.type.encode() + arr(np.concatenate(
            [li.position, li.direction, li.intensity, [li.inner_deg, li.outer_deg]]), np.float64))
    sky = scene.sky
    put("sky", sky.kind.encode() + arr(np.concatenate([sky.radiance, [sky.intensity]]), np.float64))
    if sky.image is not None:
        put("sky_image", arr(sky.image.shape, np.int64) + arr(sky.image, np.float32))
    put("grid", json.dumps(scene.grid.to_dict(), sort_keys=True).encode())
    # The [bake] table as it was then: relocate (default true) did not exist.
    put("bake", json.dumps({k: v for k, v in dict(scene.bake).items() if k != "relocate"}, sort_keys=True).encode())
    return h.hexdigest()


@pytest.mark.parametrize("path", SAMPLES, ids=lambda p: p.name)
def test_plain_scenes_keep_the_record_they_always_had(path):
    s = load_quiet(path)
    if any(m.is_textured or m.alpha_mode != "OPAQUE" or m.double_sided for m in s.materials) or s.tri_color is not None:
        pytest.skip(f"{path.name} uses textures, alpha, sides or vertex colours")
    assert s.content_hash == record_before_textures(s)


def test_content_hash_follows_content_not_path(tmp_path):
    pv = pytest.importorskip("pyvista")
    pv.Sphere().save(tmp_path / "ball.ply")
    body = WHITE + '[[object]]\nmesh = "ball.ply"\nmaterial = "white"\n' + GRID
    a = load_quiet(write_scene(tmp_path, body))
    moved = tmp_path / "elsewhere"
    moved.mkdir()
    shutil.copy(tmp_path / "ball.ply", moved / "ball.ply")
    b = load_quiet(write_scene(moved, body, name="renamed.toml"))
    assert a.content_hash == b.content_hash
    renamed = load_quiet(write_scene(tmp_path, body.replace('"white"', '"blanc"'), name="r.toml"))
    assert renamed.content_hash == a.content_hash, "material names are not content"
    for change in (body.replace("0.5, 0.5, 0.5", "0.5, 0.5, 0.6"), body.replace("dims = [2, 2, 2]", "dims = [2, 2, 3]"),
                   body + "[bake]\nbounces = 1\n", body + "[bake]\nrelocate = false\n", body + "[sky]\nradiance = 0.1\n",
                   body + '[[light]]\ntype = "point"\nposition = [0, 0, 0]\nintensity = 1\n',
                   body.replace('material = "white"\n', 'material = "white"\ntranslate = [0, 1e-3, 0]\n')):
        c = load_quiet(write_scene(tmp_path, change, name="c.toml"))
        assert c.content_hash != a.content_hash, change
        # without the bake settings (what a path-traced truth depends on): only the [bake] changes hash alike
        assert (content_hash(c, bake=False) == content_hash(a, bake=False)) == ("[bake]" in change), change


QUAD = ('[[object]]\nshape = "quad"\ncorner = [0, 0, 0]\nedge1 = [1, 0, 0]\nedge2 = [0, 1, 0]\nmaterial = "m"\n'
        + GRID)


def test_toml_material_data_is_content(tmp_path):
    write_png(tmp_path / "a.png", np.full((2, 2, 3), 100, np.uint8))
    other = np.full((2, 2, 3), 100, np.uint8)
    other[1, 1, 2] = 101  # one texel, one level
    write_png(tmp_path / "b.png", other)
    mat = '[[material]]\nname = "m"\nalbedo = 1\n'
    plain = load_quiet(write_scene(tmp_path, mat + QUAD, name="p.toml"))
    tex = load_quiet(write_scene(tmp_path, mat + 'albedo_texture = "a.png"\n' + QUAD, name="t.toml"))
    hashes = {plain.content_hash, tex.content_hash}
    for extra in ('albedo_texture = "b.png"\n', 'albedo_texture = "a.png"\ndouble_sided = true\n',
                  'albedo_texture = "a.png"\nalpha_cutoff = 0.5\n', 'albedo_texture = "a.png"\nalpha_cutoff = 0.25\n',
                  'albedo_texture = "a.png"\nalpha_mode = "BLEND"\n', 'emission = 1\nemission_texture = "a.png"\n'):
        hashes.add(load_quiet(write_scene(tmp_path, mat + extra + QUAD, name="c.toml")).content_hash)
    assert len(hashes) == 8, "every change gives its own hash"
    assert plain.content_hash == record_before_textures(plain)


def test_sampler_uvs_and_colours_are_content(tmp_path):
    write_png(tmp_path / "a.png", np.full((2, 2, 3), 100, np.uint8))
    s = load_quiet(write_scene(tmp_path, '[[material]]\nname = "m"\nalbedo = 1\nalbedo_texture = "a.png"\n' + QUAD))
    t = s.materials[0].albedo_texture

    def with_texture(**kw):
        m = dataclasses.replace(s.materials[0], albedo_texture=dataclasses.replace(t, **kw))
        return dataclasses.replace(s, materials=(m,))

    variants = [with_texture(wrap=("clamp", "repeat")), with_texture(nearest=True),
                with_texture(transform=np.array([[2.0, 0, 0], [0, 1, 0]])),
                dataclasses.replace(s, tri_uv=s.tri_uv + np.float32(0.5)),
                dataclasses.replace(s, tri_color=np.full((2, 3, 4), 0.5, np.float32))]
    hashes = {s.content_hash} | {v.content_hash for v in variants}
    assert len(hashes) == 6
    assert with_texture(name="renamed.png").content_hash == s.content_hash, "a texture's name is not content"
    two_sets = dataclasses.replace(s, tri_uv=np.concatenate([s.tri_uv, s.tri_uv], axis=2))
    uv1 = dataclasses.replace(s.materials[0], albedo_texture=dataclasses.replace(t, texcoord=1))
    assert dataclasses.replace(two_sets, materials=(uv1,)).content_hash != two_sets.content_hash


def test_what_nothing_reads_is_not_content():
    s = load_quiet(SCENES / "cornell_box.toml")
    uv = np.random.default_rng(0).random((s.triangle_count, 3, 1, 2), np.float32)
    assert dataclasses.replace(s, tri_uv=uv).content_hash == s.content_hash
    plain = Material("x", np.ones(3), np.zeros(3), alpha=0.5)  # OPAQUE ignores alpha
    assert content_hash(dataclasses.replace(s, materials=(plain,) * 4)) == content_hash(
        dataclasses.replace(s, materials=(Material("x", np.ones(3), np.zeros(3)),) * 4))
