"""Bake settings (shgrid.scene.bake_settings, shgrid.bake.options): one parser per setting for TOML, the command line and Python;
run options apart from what changes the volume."""

import dataclasses
import tomllib

import pytest

from shgrid import cli
from shgrid.bake import BakeSettings, RunOptions
from shgrid.core.errors import ShgridError
from shgrid.scene import content_hash, load_scene

from conftest import SCENES

FRAME = "# right-handed, y-up, metres\n"
BOX = """[[material]]
name = "white"
albedo = 0.5
[[object]]
shape = "box"
min = [0, 0, 0]
max = [1, 1, 1]
material = "white"
"""


def scene_text(bake):
    """A box scene with ``bake`` (TOML text) first, so that top-level keys stay top-level."""
    return FRAME + bake + BOX


def bake_table(bake):
    return tomllib.loads(scene_text(bake)).get("bake")


# --- [bake] tables ------------------------------------------------------------------------------

GOOD_TABLES = [
    "",
    "[bake]\n",
    "[bake]\nface_size = 8\nbounces = 2\nseed = 7\n",
    '[bake]\nbounces = "auto"\ntolerance = 0.01\nmax_bounces = 9\n',
    "[bake]\nface_size = 16.0\nbackface_threshold = 1\nlight_samples = 4\ntexel_samples = 2\n",
    "[bake]\nbounces = 0\nseed = 4294967295\n",
]


@pytest.mark.parametrize("text", GOOD_TABLES)
def test_table_gives_what_the_scene_hashes(tmp_path, text):
    # The content hash covers json.dumps of the [bake] values (types included): a scene whose bake
    # is replaced by from_table's reading of it hashes the same, whether the loader keeps the table
    # validated or raw.
    path = tmp_path / "s.toml"
    path.write_text(scene_text(text))
    scene = load_scene(path)
    table = BakeSettings.from_table(bake_table(text), where=str(path)).table()
    assert content_hash(dataclasses.replace(scene, bake=table)) == scene.content_hash
    assert BakeSettings.from_scene(scene) == BakeSettings(**table)


BAD_TABLES = [
    # (table, message after "s.toml: ")
    ("[bake]\nfaces_size = 3\n", 'bake.faces_size is not a key of [bake]; did you mean "face_size"? ([bake] takes: '
     "face_size, bounces, texel_samples, light_samples, seed, backface_threshold, tolerance, max_bounces, relocate)"),
    ('[bake]\nbounces = "many"\n', 'bake.bounces must be a whole number of bounces or "auto", got "many"'),
    ("[bake]\nbounces = -1\n", "bake.bounces must be at least 0, got -1"),
    ("[bake]\nface_size = 0\n", "bake.face_size must be from 1 to 4096, got 0"),
    ("[bake]\nface_size = 3.5\n", "bake.face_size must be a whole number, got a number 3.5"),
    ('[bake]\nface_size = "big"\n', "bake.face_size must be a whole number, got a string 'big'"),
    ("[bake]\ntexel_samples = true\n", "bake.texel_samples must be a whole number, got a boolean True"),
    ("[bake]\nlight_samples = 0\n", "bake.light_samples must be at least 1, got 0"),
    ("[bake]\nmax_bounces = 0\n", "bake.max_bounces must be at least 1, got 0"),
    ("[bake]\nbackface_threshold = 2\n", "bake.backface_threshold must be a fraction in [0, 1], got 2"),
    ("[bake]\nbackface_threshold = nan\n", "bake.backface_threshold must be finite, got nan"),
    ('[bake]\ntolerance = "small"\n', "bake.tolerance must be a positive fraction, got a string 'small'"),
    ("[bake]\ntolerance = 0\n", "bake.tolerance must be a positive fraction (0.001 = 0.1 %), got 0"),
    ('[bake]\nrelocate = "yes"\n', "bake.relocate must be true or false, got a string 'yes'"),
    ("[bake]\nrelocate = 1\n", "bake.relocate must be true or false, got a number 1"),
    ("bake = 3\n", "bake must be a table ([bake]), got a number 3"),
]


@pytest.mark.parametrize("text, message", BAD_TABLES)
def test_table_errors_name_the_file_and_key(text, message):
    with pytest.raises(ShgridError) as e:
        BakeSettings.from_table(bake_table(text), where="s.toml")
    assert str(e.value) == f"s.toml: {message}"


@pytest.mark.parametrize("text, message", BAD_TABLES)
def test_table_errors_are_those_of_the_scene_loader(tmp_path, text, message):
    path = tmp_path / "s.toml"
    path.write_text(scene_text(text))
    with pytest.raises(ShgridError) as e:
        load_scene(path)
    assert str(e.value) == f"{path}: {message}"


def test_seed_fits_the_kernels_32_bits():
    assert BakeSettings.from_table({"seed": 2**32 - 1}, where="s.toml").seed == 2**32 - 1
    with pytest.raises(ShgridError, match=r"^s\.toml: bake\.seed must be from 0 to 4294967295, got 4294967296$"):
        BakeSettings.from_table({"seed": 2**32}, where="s.toml")


def test_visibility_size_is_a_setting_but_not_a_bake_key():
    assert BakeSettings(visibility_size=0).visibility_size == 0
    assert "visibility_size" in BakeSettings().meta() and "visibility_size" not in BakeSettings().table()
    with pytest.raises(ShgridError, match=r"bake\.visibility_size is not a key of \[bake\]"):
        BakeSettings.from_table({"visibility_size": 4}, where="s.toml")


# --- Python and the command line --------------------------------------------------------------


def test_constructor_validates_with_the_same_parsers():
    with pytest.raises(ShgridError, match=r"^BakeSettings\.face_size must be from 1 to 4096, got 0$"):
        BakeSettings(face_size=0)
    with pytest.raises(ShgridError, match=r"^BakeSettings\.bounces must be at least 0, got -1$"):
        dataclasses.replace(BakeSettings(), bounces=-1)
    s = BakeSettings(face_size=8.0, backface_threshold=1)
    assert (type(s.face_size), type(s.backface_threshold)) == (int, float), "as the TOML parser keeps them"


def test_overrides_skip_none_and_refuse_run_options(tmp_path):
    s = BakeSettings(face_size=8)
    assert s.with_overrides({"face_size": None, "seed": 3}) == BakeSettings(face_size=8, seed=3)
    with pytest.raises(ShgridError, match=r"^brick_probes is a run option \(RunOptions\), not a bake setting"):
        s.with_overrides({"brick_probes": 4})
    with pytest.raises(ShgridError, match=r'^face_sise is not a bake setting; did you mean "face_size"\?'):
        s.with_overrides({"face_sise": 4})


@pytest.mark.parametrize("value, message", [
    ({"face_size": 0}, "--face-size must be from 1 to 4096, got 0"),
    ({"bounces": "-1"}, "--bounces must be at least 0, got -1"),
    ({"bounces": "x"}, '--bounces must be a whole number of bounces or "auto", got "x"'),
    ({"backface_threshold": 1.5}, "--backface-threshold must be a fraction in [0, 1], got 1.5"),
    ({"seed": -1}, "--seed must be from 0 to 4294967295, got -1"),
])
def test_cli_overrides_name_the_option(value, message):
    with pytest.raises(ShgridError) as e:
        BakeSettings().with_overrides(value, cli=True)
    assert str(e.value) == message


def test_cli_bounces_text():
    assert BakeSettings().with_overrides({"bounces": "3"}, cli=True).bounces == 3
    assert BakeSettings(bounces=2).with_overrides({"bounces": "auto"}, cli=True).bounces == "auto"


def test_cli_overrides_the_scene_and_refuses_bad_values(tmp_path, capsys):
    out = tmp_path / "v.exr"
    assert cli.main(["bake", str(SCENES / "furnace.toml"), "-o", str(out), "--face-size", "0"]) == 2
    assert "shgrid: error: --face-size must be from 1 to 4096, got 0" in capsys.readouterr().err
    assert cli.main(["bake", str(SCENES / "furnace.toml"), "-o", str(out), "--dims", "2", "2", "2",
                     "--face-size", "4", "--bounces", "1", "--seed", "5", "--reproducible"]) == 0
    from shgrid.volume.volume import ProbeVolume

    meta = ProbeVolume.load(out).meta["settings"]
    expected = BakeSettings.from_scene(load_scene(SCENES / "furnace.toml"), face_size=4, bounces=1, seed=5).meta()
    assert meta == expected and set(meta) == {f.name for f in dataclasses.fields(BakeSettings)}


def test_cli_help_shows_the_settings_defaults(capsys):
    with pytest.raises(SystemExit):
        cli.main(["bake", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    d = BakeSettings()
    for option, value in (("--face-size S", d.face_size), ("--bounces N|auto", d.bounces),
                          ("--light-samples N", d.light_samples), ("--seed N", d.seed)):
        assert f"{option} " in text and f"(default {value})" in text, option


# --- run options --------------------------------------------------------------------------------


def test_run_options_refuse_what_cannot_work(tmp_path):
    with pytest.raises(ShgridError, match=r"brick size must be at least 1 probe, got 0"):
        RunOptions(brick_probes=0).check()
    with pytest.raises(ShgridError, match=r"--save-cubemaps .*nodir: no such folder; create it first"):
        RunOptions(save_cubemaps=str(tmp_path / "nodir")).check()
    with pytest.raises(ShgridError, match=r"--dask keeps finished bricks on the workers"):
        RunOptions(dask="local:1", checkpoint=str(tmp_path)).check()
    RunOptions(brick_probes=3, save_cubemaps=str(tmp_path)).check()


def test_run_option_names_are_the_run_options_fields():
    """BakeSettings names RunOptions' fields when one is given as a setting: the two lists agree."""
    import dataclasses

    from shgrid.scene.bake_settings import RUN_OPTION_NAMES

    assert RUN_OPTION_NAMES == tuple(f.name for f in dataclasses.fields(RunOptions))
