"""Atomic, durable output (shgrid.core.fileio.atomic_output): the temporary's bytes reach the disk
before the rename, the rename before the folder's flush, whoever wrote the temporary; a write with no
room (a full disk, a quota, a file-size limit) is one line naming the file and its bytes."""

import errno
import os
import stat

import numpy as np
import pytest

from shgrid.core import fileio
from shgrid.core.errors import OutOfSpaceError, ShgridError

from conftest import file_size_limit


def record_fsyncs(monkeypatch):
    """Log every fsync (what the descriptor is: a folder, or a file's inode) and replace, in order."""
    log = []
    real_fsync, real_replace = os.fsync, os.replace

    def fsync(fd):
        st = os.fstat(fd)
        log.append(("fsync", "folder" if stat.S_ISDIR(st.st_mode) else "file", st.st_ino))
        real_fsync(fd)

    def replace(src, dst, *a, **k):
        log.append(("replace", os.stat(src).st_ino, os.fspath(dst)))
        real_replace(src, dst, *a, **k)

    monkeypatch.setattr(os, "fsync", fsync)
    monkeypatch.setattr(os, "replace", replace)
    return log


def test_file_is_flushed_before_the_rename_and_the_folder_after(tmp_path, monkeypatch):
    log = record_fsyncs(monkeypatch)
    out = tmp_path / "a.npy"
    with fileio.atomic_output(out) as tmp, open(tmp, "wb") as f:
        np.save(f, np.arange(5))
    ino = os.stat(out).st_ino
    assert log == [("fsync", "file", ino), ("replace", ino, str(out)), ("fsync", "folder", os.stat(tmp_path).st_ino)]
    assert np.array_equal(np.load(out), np.arange(5))


def test_a_file_a_library_wrote_through_the_path_is_flushed(tmp_path, monkeypatch):
    # np.savetxt opens and closes the path itself, as OpenEXR and pyvista do.
    log = record_fsyncs(monkeypatch)
    out = tmp_path / "a.csv"
    fileio.save_arrays(out, np.ones((2, 3)), "x")
    ino = os.stat(out).st_ino
    assert [e[:2] for e in log] == [("fsync", "file"), ("replace", ino), ("fsync", "folder")]
    assert log[0][2] == ino


def test_a_failed_write_flushes_and_replaces_nothing(tmp_path, monkeypatch):
    log = record_fsyncs(monkeypatch)
    out = tmp_path / "a.bin"
    out.write_bytes(b"old")
    with pytest.raises(RuntimeError), fileio.atomic_output(out) as tmp:
        with open(tmp, "wb") as f:
            f.write(b"half")
        raise RuntimeError("writer failed")
    assert log == [] and out.read_bytes() == b"old" and os.listdir(tmp_path) == ["a.bin"]


def test_a_folder_that_cannot_be_flushed_is_not_an_error(tmp_path, monkeypatch):
    # Some network file systems answer EINVAL to a folder's fsync: the rename has happened.
    real_fsync = os.fsync

    def fsync(fd):
        if stat.S_ISDIR(os.fstat(fd).st_mode):
            raise OSError(22, "Invalid argument")
        real_fsync(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    out = tmp_path / "a.bin"
    with fileio.atomic_output(out) as tmp, open(tmp, "wb") as f:
        f.write(b"new")
    assert out.read_bytes() == b"new"


def test_a_disk_error_at_the_flush_is_one_line_and_keeps_the_old_file(tmp_path, monkeypatch):
    def fsync(fd):
        raise OSError(5, "Input/output error")

    monkeypatch.setattr(os, "fsync", fsync)
    out = tmp_path / "a.bin"
    out.write_bytes(b"old")
    with pytest.raises(ShgridError, match=r"a\.bin: cannot write \(Input/output error\)"):
        with fileio.atomic_output(out) as tmp, open(tmp, "wb") as f:
            f.write(b"new")
    assert out.read_bytes() == b"old" and os.listdir(tmp_path) == ["a.bin"]


def test_sha256_file_is_of_the_bytes(tmp_path):
    import hashlib

    p = tmp_path / "a.bin"
    data = bytes(range(256)) * 5000
    p.write_bytes(data)
    assert fileio.sha256_file(p) == (hashlib.sha256(data).hexdigest(), len(data))


# --- no room: a full disk, a quota, a file-size limit --------------------------------------------

def write_with_numpy(tmp):  # ndarray.tofile underneath: a short write, without an errno
    with open(tmp, "wb") as f:
        np.save(f, np.zeros(20000))


def write_with_python(tmp):  # Python's own file object: OSError with EFBIG
    with open(tmp, "wb") as f:
        for _ in range(40):
            f.write(bytes(4096))


def write_through_the_path(tmp):  # a library given the path (np.savetxt opens and closes it itself)
    np.savetxt(tmp, np.zeros((4000, 3)))


@pytest.mark.parametrize("write", [write_with_numpy, write_with_python, write_through_the_path])
def test_a_write_past_the_file_size_limit_is_one_line_naming_the_file_and_its_bytes(write, tmp_path):
    out = tmp_path / "a.npy"
    out.write_bytes(b"old")
    with file_size_limit(50_000), pytest.raises(OutOfSpaceError) as err:
        with fileio.atomic_output(out, size=160_128) as tmp:
            write(tmp)
    msg = str(err.value)
    assert msg == (f"{out}: file too large for this process's file-size limit: it needs about 160,128 bytes "
                   "(156.4 KiB) and the limit (ulimit -f) is 50,000 bytes (48.8 KiB); raise the limit "
                   "(ulimit -f unlimited), then run the command again")
    assert out.read_bytes() == b"old" and os.listdir(tmp_path) == ["a.npy"]  # the temporary is gone


def test_without_a_size_the_line_gives_the_bytes_written(tmp_path):
    out = tmp_path / "a.npy"
    with file_size_limit(10_000), pytest.raises(OutOfSpaceError, match=r"a\.npy: file too large .*: it needs more than the 10,000 bytes "
                                              r"\(9\.8 KiB\) written when the write failed and the limit"):
        with fileio.atomic_output(out) as tmp:
            write_with_python(tmp)
    assert os.listdir(tmp_path) == []


def test_a_library_that_swallows_the_error_leaves_no_file_cut_at_the_limit(tmp_path):
    # VTK logs a failed write and returns: the temporary ends at the limit, and is refused.
    out = tmp_path / "a.vtk"

    def careless(tmp):
        try:
            write_with_python(tmp)
        except OSError:
            pass

    with file_size_limit(8192), pytest.raises(OutOfSpaceError, match=r"a\.vtk: file too large"):
        with fileio.atomic_output(out) as tmp:
            careless(tmp)
    assert os.listdir(tmp_path) == []


def fake_disk(monkeypatch, free):
    import collections
    import shutil

    usage = collections.namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda path: usage(10 * free, 9 * free, free))


@pytest.mark.parametrize("code, text", [(errno.ENOSPC, "no space left on the device"),
                                        (errno.EDQUOT, "disk quota exceeded")])
def test_a_full_disk_or_quota_is_one_line_with_the_free_space(code, text, tmp_path, monkeypatch):
    # ENOSPC/EDQUOT at the flush: file systems with delayed allocation (and NFS) report it there.
    fake_disk(monkeypatch, 4096)

    def fsync(fd):
        raise OSError(code, os.strerror(code))

    monkeypatch.setattr(os, "fsync", fsync)
    out = tmp_path / "a.json"
    out.write_bytes(b"old")
    with pytest.raises(OutOfSpaceError) as err:
        fileio.save_arrays(out, np.zeros((100, 3)), "x")
    msg = str(err.value)
    assert msg.startswith(f"{out}: {text}: it needs about ") and "\n" not in msg
    if code == errno.ENOSPC:
        assert msg.endswith(f" and 4,096 bytes (4.0 KiB) are free on its file system; free space in {tmp_path} "
                            "(or write the file elsewhere), then run the command again"), msg
    else:
        assert msg.endswith(", more than the quota leaves, while 4,096 bytes (4.0 KiB) are free on its file "
                            "system; free space within your quota or have it raised, then run the command again"), msg
    assert out.read_bytes() == b"old" and os.listdir(tmp_path) == ["a.json"]


def test_no_room_is_found_in_the_errno_the_message_or_the_temporary(tmp_path):
    assert fileio.no_room_errno(OSError(errno.ENOSPC, "x")) == errno.ENOSPC
    # A library's message ending in the system's text, wrapped in another exception.
    try:
        try:
            raise RuntimeError(f'Failed to write pixel data to image file "x". {os.strerror(errno.EDQUOT)}.')
        except RuntimeError as e:
            raise ShgridError("x: cannot write") from e
    except ShgridError as e:
        assert fileio.no_room_errno(e) == errno.EDQUOT
    assert fileio.no_room_errno(RuntimeError("bad header")) is None
    tmp = tmp_path / "t"
    tmp.write_bytes(b"12345678")
    assert fileio.no_room_errno(OSError("100 requested and 8 written"), tmp) is None  # the disk takes a byte
    with file_size_limit(8):
        found = fileio.no_room_errno(OSError("100 requested and 8 written"), tmp)
    assert found == errno.EFBIG
