"""The checkpoint store (shgrid.bake.store): interrupted and killed bakes resume to the same bytes,
and a checkpoint of another bake is refused."""

import os
import re
import signal
import subprocess
import sys

import pytest

import shgrid.bake.runners as runners
from shgrid import cli

from conftest import SCENES, child_env, file_size_limit

FURNACE = str(SCENES / "furnace.toml")
BAKE_ARGS = ["--face-size", "8", "--bounces", "8", "--brick", "4", "--reproducible"]  # 3 bounce passes


def test_interrupted_bake_resumes_to_identical_bytes(tmp_path, monkeypatch, capsys):
    ref = tmp_path / "ref.exr"
    assert cli.main(["bake", FURNACE, "-o", str(ref), *BAKE_ARGS]) == 0
    out = tmp_path / "v.exr"
    real = runners.bounce_brick
    calls = {"n": 0}

    def flaky(*a, **k):  # Ctrl-C in the middle of the second bounce pass
        calls["n"] += 1
        if calls["n"] == 10:
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(runners, "bounce_brick", flaky)
    assert cli.main(["bake", FURNACE, "-o", str(out), *BAKE_ARGS]) == 2
    assert "--resume" in capsys.readouterr().err
    ckpt = tmp_path / "v.exr.checkpoint"
    assert not out.exists() and (ckpt / "manifest.json").exists()
    done = sorted(p.name for p in ckpt.iterdir())
    assert sum(n.startswith("capture_") for n in done) == 7 and sum(n.startswith("bounce_") for n in done) >= 7
    monkeypatch.setattr(runners, "bounce_brick", real)
    # Without --resume the checkpoint is not silently thrown away.
    assert cli.main(["bake", FURNACE, "-o", str(out), *BAKE_ARGS]) == 2
    assert "pass --resume to continue it, or --force to start over" in capsys.readouterr().err
    captured = {"n": 0}
    real_capture = runners.capture_brick

    def counting(*a, **k):
        captured["n"] += 1
        return real_capture(*a, **k)

    monkeypatch.setattr(runners, "capture_brick", counting)
    assert cli.main(["bake", FURNACE, "-o", str(out), *BAKE_ARGS, "--resume"]) == 0
    assert captured["n"] == 0                         # no finished brick was redone
    assert out.read_bytes() == ref.read_bytes()       # byte-identical to the uninterrupted bake
    assert not ckpt.exists()                          # a finished bake leaves no checkpoint


# Bakes that SIGKILL themselves at a chosen point of the fourth brick (index 3): deterministic,
# where a kill timed from outside races a fast machine. "capture": inside its capture, computed but
# nothing stored; "rename": its rays stored, its capture file fully written to a temporary but
# not yet renamed into place (the brick is whole only once that rename happens).
KILL_IN_FOURTH_BRICK = """
import os, signal, sys
import shgrid.bake.runners as runners
from shgrid import cli
def die():
    os.kill(os.getpid(), signal.SIGKILL)
if sys.argv[1] == "capture":
    real, calls = runners.capture_brick, []
    def capture_then_die(*a, **k):
        calls.append(1)
        out = real(*a, **k)
        if len(calls) == 4:
            die()
        return out
    runners.capture_brick = capture_then_die
else:
    real_replace = os.replace
    def replace(src, dst, *a, **k):
        if os.path.basename(dst) == "capture_00003.npz":
            die()
        return real_replace(src, dst, *a, **k)
    os.replace = replace
sys.exit(cli.main(sys.argv[2:]))
"""


@pytest.mark.parametrize("where", ["capture", "rename"])
def test_killed_bake_resumes(where, tmp_path):
    out = tmp_path / "v.exr"
    args = ["bake", FURNACE, "-o", str(out), *BAKE_ARGS]
    r = subprocess.run([sys.executable, "-c", KILL_IN_FOURTH_BRICK, where, *args], env=child_env(), capture_output=True,
                       timeout=300)
    assert r.returncode == -signal.SIGKILL, r.stderr.decode(errors="replace")
    ckpt = tmp_path / "v.exr.checkpoint"
    whole = {f"{kind}_{i:05d}.{ext}" for i in range(3) for kind, ext in (("capture", "npz"), ("rays", "npy"))}
    left = {p.name for p in ckpt.iterdir()} - {"manifest.json"} - whole
    assert not out.exists() and (ckpt / "manifest.json").exists() and whole <= {p.name for p in ckpt.iterdir()}
    if where == "capture":
        assert left == set()
    else:
        assert "rays_00003.npy" in left and any(n.startswith(".capture_00003.npz.tmp-") for n in left), left
    assert cli.main([*args, "--resume"]) == 0
    ref = tmp_path / "ref.exr"
    assert cli.main(["bake", FURNACE, "-o", str(ref), *BAKE_ARGS]) == 0
    assert out.read_bytes() == ref.read_bytes()


def test_resume_refuses_another_bake(tmp_path, capsys, monkeypatch):
    out = tmp_path / "v.exr"
    assert cli.main(["bake", FURNACE, "-o", str(out), *BAKE_ARGS, "--keep-checkpoint"]) == 0
    assert (tmp_path / "v.exr.checkpoint").exists()
    out.unlink()
    assert cli.main(["bake", FURNACE, "-o", str(out), "--face-size", "4", "--bounces", "4", "--brick", "4",
                     "--resume"]) == 2
    assert "the checkpoint is of another bake (settings differ)" in capsys.readouterr().err
    assert cli.main(["bake", FURNACE, "-o", str(out), *BAKE_ARGS, "--force"]) == 0
    assert out.exists() and not (tmp_path / "v.exr.checkpoint").exists()


def test_resumed_bake_saves_the_same_cube_maps(tmp_path, monkeypatch, capsys):
    # 7 bricks of 4 probes, 3 bounce passes. The interruption comes in the last pass, after brick 0:
    # probe (0, 0, 0) is in brick 0, whose maps the resumed bake gathers again; probe (1, 1, 1) is
    # in brick 3, bounced after the interruption.
    probes = ["--probe", "0", "0", "0", "--probe", "1", "1", "1"]
    (tmp_path / "ref").mkdir()
    (tmp_path / "maps").mkdir()
    assert cli.main(["bake", FURNACE, "-o", str(tmp_path / "ref.exr"), *BAKE_ARGS,
                     "--save-cubemaps", str(tmp_path / "ref"), *probes]) == 0
    real = runners.bounce_brick
    calls = {"n": 0}

    def flaky(*a, **k):  # Ctrl-C at brick 1 of the third bounce pass
        calls["n"] += 1
        if calls["n"] == 16:
            raise KeyboardInterrupt
        return real(*a, **k)

    args = ["bake", FURNACE, "-o", str(tmp_path / "v.exr"), *BAKE_ARGS, "--save-cubemaps", str(tmp_path / "maps"),
            *probes]
    monkeypatch.setattr(runners, "bounce_brick", flaky)
    assert cli.main(args) == 2
    assert not list((tmp_path / "maps").iterdir())
    monkeypatch.setattr(runners, "bounce_brick", real)
    assert cli.main([*args, "--resume"]) == 0
    capsys.readouterr()
    for name in ("probe_0_0_0.exr", "probe_1_1_1.exr"):
        assert (tmp_path / "maps" / name).read_bytes() == (tmp_path / "ref" / name).read_bytes(), name
    assert (tmp_path / "v.exr").read_bytes() == (tmp_path / "ref.exr").read_bytes()


def damage(ckpt):
    """Damage four bricks of a finished checkpoint four ways; the names of the damaged files."""
    import json

    truncated, flipped, emptied = ckpt / "capture_00001.npz", ckpt / "rays_00002.npy", ckpt / "bounce_001_00003.npy"
    data = truncated.read_bytes()
    truncated.write_bytes(data[: len(data) // 2])
    data = bytearray(flipped.read_bytes())
    data[len(data) // 2] ^= 0x01  # one bit of the rays' payload: still a loadable .npy
    flipped.write_bytes(bytes(data))
    emptied.write_bytes(b"")
    mpath = ckpt / "manifest.json"
    manifest = json.loads(mpath.read_text())
    last = max(n for n in manifest["bricks"] if n.startswith("bounce_"))  # the last brick committed
    del manifest["bricks"][last]
    mpath.write_text(json.dumps(manifest))
    return {truncated.name, flipped.name, emptied.name, last}


def test_resume_rebakes_damaged_bricks_to_identical_bytes(tmp_path, monkeypatch, capsys):
    ref = tmp_path / "ref.exr"
    assert cli.main(["bake", FURNACE, "-o", str(ref), *BAKE_ARGS]) == 0
    out = tmp_path / "v.exr"
    assert cli.main(["bake", FURNACE, "-o", str(out), *BAKE_ARGS, "--keep-checkpoint"]) == 0
    out.unlink()
    ckpt = tmp_path / "v.exr.checkpoint"
    damaged = damage(ckpt)
    captured = []
    real_capture = runners.capture_brick

    def counting(scene, s, b0, b1, *a, **k):
        captured.append(b0)
        return real_capture(scene, s, b0, b1, *a, **k)

    monkeypatch.setattr(runners, "capture_brick", counting)
    capsys.readouterr()
    assert cli.main(["bake", FURNACE, "-o", str(out), *BAKE_ARGS, "--resume", "--keep-checkpoint"]) == 0
    warned = [line for line in capsys.readouterr().err.splitlines() if line.startswith("shgrid: warning: ")]
    named = sorted(os.path.basename(line.split(": ")[2]) for line in warned)
    assert named == sorted(damaged)  # one warning per damaged file, each naming it
    assert all(line.endswith("; baking it again") for line in warned)
    assert sorted(captured) == [4, 8]  # bricks 1 and 2 (4 probes each) captured again, no other
    assert out.read_bytes() == ref.read_bytes()
    # The checkpoint is whole again: a second resume reuses every brick, silently.
    out.unlink()
    captured.clear()
    assert cli.main(["bake", FURNACE, "-o", str(out), *BAKE_ARGS, "--resume"]) == 0
    assert "warning" not in capsys.readouterr().err
    assert captured == [] and out.read_bytes() == ref.read_bytes()


def test_missing_brick_recorded_in_the_manifest_is_rebaked(tmp_path, capsys):
    ref = tmp_path / "ref.exr"
    assert cli.main(["bake", FURNACE, "-o", str(ref), *BAKE_ARGS]) == 0
    out = tmp_path / "v.exr"
    assert cli.main(["bake", FURNACE, "-o", str(out), *BAKE_ARGS, "--keep-checkpoint"]) == 0
    out.unlink()
    gone = tmp_path / "v.exr.checkpoint" / "bounce_002_00005.npy"
    gone.unlink()
    capsys.readouterr()
    assert cli.main(["bake", FURNACE, "-o", str(out), *BAKE_ARGS, "--resume"]) == 0
    warned = [line for line in capsys.readouterr().err.splitlines() if line.startswith("shgrid: warning: ")]
    assert warned == [f"shgrid: warning: {gone}: checkpoint brick is missing; baking it again"]
    assert out.read_bytes() == ref.read_bytes()


# --- no room: a brick, the manifest or the volume cannot be written ------------------------------

SMALL_BAKE = ["--face-size", "4", "--bounces", "3", "--brick", "4", "--reproducible"]


@pytest.fixture(scope="module")
def small_reference(tmp_path_factory):
    """The bytes of an uninterrupted reproducible bake of the furnace with SMALL_BAKE."""
    ref = tmp_path_factory.mktemp("ref") / "ref.exr"
    assert cli.main(["bake", FURNACE, "-o", str(ref), *SMALL_BAKE]) == 0
    return ref.read_bytes()


def assert_checkpoint_whole(ckpt):
    """Every file of the checkpoint is recorded in its manifest with the right checksum, and nothing else
    is there (no temporary, no unrecorded brick); the names recorded."""
    import json

    from shgrid.core.fileio import sha256_file

    bricks = json.loads((ckpt / "manifest.json").read_text())["bricks"]
    assert {p.name for p in ckpt.iterdir()} == set(bricks) | {"manifest.json"}
    for name, entry in bricks.items():
        assert sha256_file(ckpt / name) == (entry["sha256"], entry["bytes"]), name
    return set(bricks)


def one_error_line(err):
    assert "Traceback" not in err, err
    lines = [line for line in err.splitlines() if line.startswith("shgrid:")]
    assert len(lines) == 1 and lines[0].startswith("shgrid: error: "), err
    return lines[0][len("shgrid: error: "):]


# A bake whose file-size limit (RLIMIT_FSIZE, ulimit -f) drops to half a rays file once its fourth
# brick is traced: that brick's rays cannot be written (EFBIG, as a full disk gives ENOSPC).
LIMIT_IN_FOURTH_BRICK = """
import resource, sys
import shgrid.bake.runners as runners
from shgrid import cli
real, calls = runners.capture_brick, []
def capture_then_limit(*a, **k):
    out = real(*a, **k)
    calls.append(1)
    if len(calls) == 4:
        resource.setrlimit(resource.RLIMIT_FSIZE, (out["rays"].nbytes // 2, resource.RLIM_INFINITY))
    return out
runners.capture_brick = capture_then_limit
sys.exit(cli.main(sys.argv[1:]))
"""


def counting(monkeypatch, name):
    """Replace runners.NAME with a wrapper that records each call's first probe; the list of them."""
    calls, real = [], getattr(runners, name)

    def wrapper(scene, s, b0, *a, **k):
        calls.append(b0)
        return real(scene, s, b0, *a, **k)

    monkeypatch.setattr(runners, name, wrapper)
    return calls


def test_a_brick_with_no_room_stops_the_bake_keeps_the_others_and_resumes(tmp_path, small_reference, monkeypatch,
                                                                         capsys):
    out = tmp_path / "v.exr"
    args = ["bake", FURNACE, "-o", str(out), *SMALL_BAKE]
    r = subprocess.run([sys.executable, "-c", LIMIT_IN_FOURTH_BRICK, *args], env=child_env(drop=("SHGRID_DEBUG",)),
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2, r.stderr
    line = one_error_line(r.stderr)
    ckpt = tmp_path / "v.exr.checkpoint"
    rays = ckpt / "rays_00003.npy"
    m = re.fullmatch(rf"{re.escape(str(rays))}: file too large for this process's file-size limit: it needs about "
                     r"([\d,]+) bytes \(.*\) and the limit \(ulimit -f\) is ([\d,]+) bytes \(.*\); raise the limit "
                     r"\(ulimit -f unlimited\), then run the same command with --resume \(the finished bricks are "
                     rf"kept in {re.escape(str(ckpt))}\)", line)
    assert m, line
    needed, limit = (int(g.replace(",", "")) for g in m.groups())
    # Bricks 0-2 whole and recorded; nothing of brick 3 (no half-written rays, no temporary).
    assert assert_checkpoint_whole(ckpt) == {f"{kind}_{i:05d}.{ext}" for i in range(3)
                                             for kind, ext in (("capture", "npz"), ("rays", "npy"))}
    assert not out.exists()
    captured = counting(monkeypatch, "capture_brick")
    assert cli.main([*args, "--resume", "--keep-checkpoint"]) == 0
    assert "warning" not in capsys.readouterr().err     # nothing to drop: the checkpoint held only whole bricks
    assert captured == [12, 16, 20, 24]                 # only the bricks that were not finished
    assert out.read_bytes() == small_reference           # byte-identical to the uninterrupted bake
    # The bytes named are the brick's: its array and a .npy header (128 bytes counted, 64 to 192 written).
    assert limit < needed and abs(needed - rays.stat().st_size) <= 64, (needed, rays.stat().st_size)


def test_a_manifest_with_no_room_drops_its_brick_and_keeps_the_old_manifest(tmp_path, small_reference, monkeypatch,
                                                                            capsys):
    out = tmp_path / "v.exr"
    # Bricks of one probe (the same volume, whatever the brick size): a bounce brick is smaller than
    # the manifest, so the first one is written and the manifest that records it cannot be.
    args = ["bake", FURNACE, "-o", str(out), *SMALL_BAKE, "--brick", "1", "--keep-checkpoint"]
    ckpt = tmp_path / "v.exr.checkpoint"
    real, before = runners.bounce_brick, {}
    with file_size_limit() as set_limit:
        def bounce_then_limit(*a, **k):
            if not before:
                before["manifest"] = (ckpt / "manifest.json").read_bytes()
                set_limit(len(before["manifest"]))
            return real(*a, **k)

        monkeypatch.setattr(runners, "bounce_brick", bounce_then_limit)
        code = cli.main(args)
    assert code == 2
    line = one_error_line(capsys.readouterr().err)
    assert line.startswith(f"{ckpt / 'manifest.json'}: file too large for this process's file-size limit: it needs "
                           "about "), line
    assert line.endswith(f"then run the same command with --resume (the finished bricks are kept in {ckpt})"), line
    assert (ckpt / "manifest.json").read_bytes() == before["manifest"]  # the old manifest, whole
    assert not any(n.startswith("bounce_") for n in assert_checkpoint_whole(ckpt))  # its brick removed again
    monkeypatch.setattr(runners, "bounce_brick", real)
    captured = counting(monkeypatch, "capture_brick")
    assert cli.main([*args, "--resume"]) == 0
    assert "warning" not in capsys.readouterr().err and captured == []
    assert out.read_bytes() == small_reference


def test_a_volume_with_no_room_keeps_every_brick_and_resume_only_writes_it(tmp_path, small_reference, monkeypatch,
                                                                         capsys):
    from shgrid.volume import fileformat

    out = tmp_path / "v.exr"
    args = ["bake", FURNACE, "-o", str(out), *SMALL_BAKE]
    ckpt = tmp_path / "v.exr.checkpoint"
    real = fileformat.write_volume
    with file_size_limit() as set_limit:
        def limited(*a, **k):  # the OpenEXR library writes it, and fails its own way ("File too large.")
            set_limit(4096)
            return real(*a, **k)

        monkeypatch.setattr(fileformat, "write_volume", limited)
        code = cli.main(args)
    assert code == 2
    line = one_error_line(capsys.readouterr().err)
    assert re.fullmatch(rf"{re.escape(str(out))}: file too large for this process's file-size limit: it needs about "
                        r"[\d,]+ bytes \(.*\) and the limit \(ulimit -f\) is 4,096 bytes \(4\.0 KiB\); raise the limit "
                        r"\(ulimit -f unlimited\), then run the same command with --resume: every brick is kept in "
                        rf"{re.escape(str(ckpt))}, so it only writes the volume", line), line
    assert sorted(os.listdir(tmp_path)) == ["v.exr.checkpoint"]  # no volume, no temporary, the checkpoint
    names = assert_checkpoint_whole(ckpt)
    # 7 bricks; 3 bounces: the capture gives reflection 1, one bounce pass reflections 2 and 3
    assert sum(n.startswith("capture_") for n in names) == 7 and sum(n.startswith("bounce_") for n in names) == 7
    monkeypatch.setattr(fileformat, "write_volume", real)
    captured, bounced = counting(monkeypatch, "capture_brick"), counting(monkeypatch, "bounce_brick")
    assert cli.main([*args, "--resume"]) == 0
    assert captured == [] and bounced == []                   # nothing baked again
    assert out.read_bytes() == small_reference and not ckpt.exists()
