"""Bake size (shgrid.bake.estimate): memory and disk estimates, brick size, the refusal of bakes that do not fit."""

import os

import pytest

from shgrid.bake import BakeSettings, bake, brick_size, estimate
from shgrid.bake.estimate import BRICK_RAY_BUDGET
from shgrid.core.errors import ShgridError
from shgrid.scene import load_scene

from conftest import SCENES, write_scene


def test_memory_estimate_refuses_huge_grids(tmp_path, monkeypatch):
    import tempfile

    (tmp_path / "tmp").mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp"))  # where the bake's temporary store goes
    scene = load_scene(write_scene(tmp_path, "[grid]\nmin = [0, 0, 0]\nmax = [100, 100, 100]\ndims = [400, 400, 400]\n"))
    s = BakeSettings.from_scene(scene, face_size=8)
    est = estimate(scene, s)
    assert est["memory"] > 50 * 2**30
    with pytest.raises(ShgridError, match=r"64,000,000 probes needs about \d+\.\d GiB of memory .* use fewer probes"):
        bake(scene, s)
    assert not list((tmp_path / "tmp").iterdir()), "the refused bake left no folder"


def test_brick_size_bounds_memory(tmp_path):
    scene = load_scene(SCENES / "furnace.toml")
    s = BakeSettings.from_scene(scene, face_size=16)
    small, large = estimate(scene, s, brick_probes=1), estimate(scene, s, brick_probes=27)
    assert small["memory"] < large["memory"]
    # the same data on disk; more bricks only add their files' headers (a few KiB a brick)
    extra = small["probes"] - -(-large["probes"] // 27)
    assert 0 < small["disk"] - large["disk"] <= 4096 * extra
    assert (small["brick"], large["brick"]) == (1, 27)
    # Without a brick size: as many probes as fit the ray budget, at least one, at most the grid.
    assert brick_size(scene, s) == min(scene.grid.count, BRICK_RAY_BUDGET // (6 * 16**2))
    assert brick_size(scene, BakeSettings.from_scene(scene, face_size=4096)) == 1


def fake_free_disk(monkeypatch, free):
    import collections
    import shutil

    usage = collections.namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda path: usage(10 * free + 1, 9 * free, free))


def test_a_bake_whose_checkpoint_and_volume_do_not_fit_is_refused_before_tracing(tmp_path, monkeypatch, capsys):
    import shgrid.bake.runners as runners
    from shgrid import cli

    scene = load_scene(SCENES / "furnace.toml")
    s = BakeSettings.from_scene(scene, face_size=4, bounces=3)
    est = estimate(scene, s, brick_probes=4)
    # Room for the checkpoint alone (within the 90 % margin), not for the volume too.
    fake_free_disk(monkeypatch, int(est["disk"] / 0.9) + 1)
    monkeypatch.setattr(runners, "capture_brick", lambda *a, **k: pytest.fail("traced"))
    out = tmp_path / "v.exr"
    assert cli.main(["bake", str(SCENES / "furnace.toml"), "-o", str(out), "--face-size", "4", "--bounces", "3",
                     "--brick", "4"]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith(f"shgrid: error: the bake of 27 probes needs about {est['disk']:,} bytes") and (
        f"for the checkpoint {out}.checkpoint and {est['volume']:,} bytes" in err and f"for the volume {out}" in err
        and "free space, or use a smaller --face-size" in err), err
    assert os.listdir(tmp_path) == []  # nothing written, no checkpoint begun


def test_a_resumed_bake_needs_room_only_for_what_is_not_baked(tmp_path, monkeypatch):
    from shgrid.bake.estimate import check_size

    scene = load_scene(SCENES / "furnace.toml")
    s = BakeSettings.from_scene(scene, face_size=4, bounces=3)
    est = estimate(scene, s, brick_probes=4)
    ckpt = tmp_path / "v.exr.checkpoint"
    ckpt.mkdir()
    (ckpt / "rays_00000.npy").write_bytes(bytes(est["disk"] // 2))  # half the checkpoint is there
    left = est["disk"] - est["disk"] // 2 + est["volume"]
    fake_free_disk(monkeypatch, int(left / 0.9) + 1)
    assert check_size(scene, s, 4, str(ckpt), str(tmp_path / "v.exr"))["disk"] == est["disk"]
    fake_free_disk(monkeypatch, int(left / 0.9) - 1)
    with pytest.raises(ShgridError, match=rf"needs about {est['disk'] - est['disk'] // 2:,} bytes .* for the "
                                          "checkpoint"):
        check_size(scene, s, 4, str(ckpt), str(tmp_path / "v.exr"))


def test_disk_estimates_cover_what_a_bake_writes(tmp_path):
    from shgrid import cli

    scene = load_scene(SCENES / "furnace.toml")
    s = BakeSettings.from_scene(scene, face_size=4, bounces=3)
    est = estimate(scene, s, brick_probes=4)
    out = tmp_path / "v.exr"
    assert cli.main(["bake", str(SCENES / "furnace.toml"), "-o", str(out), "--face-size", "4", "--bounces", "3",
                     "--brick", "4", "--keep-checkpoint"]) == 0
    bricks = sum(p.stat().st_size for p in (tmp_path / "v.exr.checkpoint").iterdir() if p.name != "manifest.json")
    # The checkpoint's estimate leaves the .npy headers out (under 1 KiB a file); the volume's is a bound.
    files = len(list((tmp_path / "v.exr.checkpoint").iterdir())) - 1
    assert est["disk"] <= bricks <= est["disk"] + 1024 * files, (est["disk"], bricks)
    assert out.stat().st_size <= est["volume"]
