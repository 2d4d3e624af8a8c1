"""The checkpoint store (shgrid.bake.store): interrupted and killed bakes resume to the same bytes,
and a checkpoint of another bake is refused."""

import os
import signal
import subprocess
import sys

import pytest

import shgrid.bake.runners as runners
from shgrid import cli

from conftest import SCENES, child_env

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
