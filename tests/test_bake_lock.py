"""One bake per output (shgrid.bake.lock): a second bake of the same output is refused at once, a
stale lock is taken over with a warning, another host's lock is respected unless --force."""

import json
import os
import socket
import subprocess
import sys
import time

import pytest

from shgrid import cli
from shgrid.bake import RunOptions, bake
from shgrid.bake.lock import bake_lock, lock_path
from shgrid.core.errors import ShgridError
from shgrid.scene import load_scene

from conftest import SCENES, child_env

FURNACE = str(SCENES / "furnace.toml")
BAKE_ARGS = ["--face-size", "4", "--bounces", "1", "--brick", "9", "--reproducible"]
WAIT_S = 120  # generous: the child loads OpenCL and the scene on a shared machine

# A bake that stops in its first brick until told to go on: it holds the lock meanwhile.
PAUSED_BAKE = """
import os, sys, time
import shgrid.bake.runners as runners
from shgrid import cli
started, go = sys.argv[1], sys.argv[2]
real = runners.capture_brick
def paused(*a, **k):
    open(started, "w").close()
    while not os.path.exists(go):
        time.sleep(0.05)
    return real(*a, **k)
runners.capture_brick = paused
sys.exit(cli.main(sys.argv[3:]))
"""


def wait_for(path, proc):
    deadline = time.monotonic() + WAIT_S
    while not os.path.exists(path):
        assert proc.poll() is None, proc.communicate()[1].decode(errors="replace")
        assert time.monotonic() < deadline, "the first bake did not start"
        time.sleep(0.05)


def errors_and_warnings(err):
    return [line for line in err.splitlines() if line.startswith("shgrid: ")]


def test_second_bake_of_the_same_output_is_refused_while_the_first_runs(tmp_path, capsys):
    out = tmp_path / "v.exr"
    started, go = tmp_path / "started", tmp_path / "go"
    args = ["bake", FURNACE, "-o", str(out), *BAKE_ARGS]
    first = subprocess.Popen([sys.executable, "-c", PAUSED_BAKE, str(started), str(go), *args], env=child_env(),
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        wait_for(started, first)
        lock = tmp_path / "v.exr.checkpoint.lock"
        rec = json.loads(lock.read_text())
        assert (rec["pid"], rec["host"]) == (first.pid, socket.gethostname())
        capsys.readouterr()
        t0 = time.monotonic()
        for extra in ([], ["--force"], ["--resume"]):  # not even --force takes a live bake's output
            assert cli.main([*args, *extra]) == 2
            lines = errors_and_warnings(capsys.readouterr().err)
            assert len(lines) == 1 and lines[0].startswith(f"shgrid: error: {out}: another bake is writing it "
                                                           f"(process {first.pid} on {socket.gethostname()}")
            assert f"stop process {first.pid}" in lines[0]
        assert time.monotonic() - t0 < 5  # refused at once, before loading or baking anything
        assert not out.exists() and lock.exists()
    finally:
        go.touch()
        _, err = first.communicate(timeout=WAIT_S)
    assert first.returncode == 0, err.decode(errors="replace")
    assert out.exists() and not lock.exists()


def dead_pid():
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def write_lock(path, pid, host):
    path.write_text(json.dumps({"pid": pid, "host": host, "started": "2026-01-01 00:00:00"}))


def test_stale_lock_is_taken_over_with_a_warning(tmp_path, capsys):
    out = tmp_path / "v.exr"
    lock = tmp_path / "v.exr.checkpoint.lock"
    pid = dead_pid()
    write_lock(lock, pid, socket.gethostname())
    capsys.readouterr()
    assert cli.main(["bake", FURNACE, "-o", str(out), *BAKE_ARGS]) == 0
    lines = errors_and_warnings(capsys.readouterr().err)
    assert lines == [f"shgrid: warning: {lock}: taking over the lock of a bake that is gone (process {pid} on "
                     "this host); its finished bricks can be resumed"]
    assert out.exists() and not lock.exists()


def test_another_hosts_lock_is_respected_unless_forced(tmp_path, capsys):
    out = tmp_path / "v.exr"
    lock = tmp_path / "v.exr.checkpoint.lock"
    write_lock(lock, os.getpid(), "some-other-host.invalid")
    capsys.readouterr()
    assert cli.main(["bake", FURNACE, "-o", str(out), *BAKE_ARGS]) == 2
    lines = errors_and_warnings(capsys.readouterr().err)
    assert len(lines) == 1 and "on some-other-host.invalid" in lines[0] and "pass --force to take its lock over" in lines[0]
    assert lock.exists() and not out.exists()
    assert cli.main(["bake", FURNACE, "-o", str(out), *BAKE_ARGS, "--force"]) == 0
    lines = errors_and_warnings(capsys.readouterr().err)
    assert lines == [f"shgrid: warning: {lock}: taking over the lock of host some-other-host.invalid (process "
                     f"{os.getpid()}), as --force asks; its finished bricks can be resumed"]
    assert out.exists() and not lock.exists()


def test_a_lock_being_written_is_respected_and_an_old_unreadable_one_taken_over(tmp_path):
    ckpt = str(tmp_path / "c")
    lock = tmp_path / "c.lock"
    lock.write_text("")  # what a crash between the lock's creation and its write leaves
    with pytest.raises(ShgridError, match="another bake is writing it \\(no readable record"):
        with bake_lock(ckpt):
            pass
    old = time.time() - 3600
    os.utime(lock, (old, old))
    with pytest.warns(UserWarning, match="taking over an unreadable lock"), bake_lock(ckpt) as path:
        assert path == str(lock) and json.loads(lock.read_text())["pid"] == os.getpid()
    assert not lock.exists()


def test_the_python_api_locks_its_checkpoint_and_the_cli_lock_is_reentrant(tmp_path):
    scene = load_scene(FURNACE)
    ckpt = str(tmp_path / "c")
    opts = RunOptions(brick_probes=9, checkpoint=ckpt, reproducible=True)
    write_lock(tmp_path / "c.lock", os.getppid(), socket.gethostname())  # a live process on this host
    with pytest.raises(ShgridError, match=rf"{ckpt}: another bake is writing it \(process {os.getppid()}"):
        bake(scene, options=opts)
    os.remove(lock_path(ckpt))
    with bake_lock(ckpt):  # as the CLI holds it around bake()
        bake(scene, options=opts)
        assert os.path.exists(lock_path(ckpt))
    assert not os.path.exists(lock_path(ckpt))


def test_a_lock_with_no_room_is_one_line_and_leaves_no_lock(tmp_path, monkeypatch):
    import errno

    from shgrid.core.errors import OutOfSpaceError

    def fsync(fd):  # the disk fills up as the lock's record is flushed
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "fsync", fsync)
    ckpt = str(tmp_path / "c")
    with pytest.raises(OutOfSpaceError, match=rf"^{tmp_path / 'c.lock'}: no space left on the device: it needs about "
                                              r"\d+ bytes and .* are free on its file system; free space in "):
        with bake_lock(ckpt):
            pass
    assert os.listdir(tmp_path) == []  # no empty lock left to hold the next bake off
