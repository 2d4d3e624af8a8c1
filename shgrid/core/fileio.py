"""Atomic output and the small array formats of the CLI (.npy, .npz, .json, .csv).

Every file shgrid writes goes through :func:`atomic_output`: a temporary file in the destination
folder, flushed to the disk (``os.fsync``), then ``os.replace`` and a flush of the folder, so an
interrupted or failed run, or a power loss, leaves no half-written file and the previous result
untouched (docs/durability.md says what the disk must do for that). A write that runs out of room
(a full disk, a quota, a file-size limit), whoever made it, becomes one :class:`OutOfSpaceError` line
naming the file and the bytes it needed (:func:`out_of_space`). Arrays are read with
``allow_pickle=False``: user files are never unpickled.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import secrets
import shutil
import zipfile
import zlib
from pathlib import Path

import numpy as np

from .errors import OutOfSpaceError, ShgridError

ARRAY_SUFFIXES = (".npy", ".npz", ".json", ".csv")
# What np.load and the members of an .npz raise on a damaged file: truncated (EOFError, BadZipFile),
# bad CRC (BadZipFile), bad compressed data (zlib.error), a bad .npy header (ValueError), a
# damaged zip directory's compression method or version (NotImplementedError) or encryption flag
# (RuntimeError: "password required").
NPZ_ERRORS = (ValueError, OSError, EOFError, zipfile.BadZipFile, zlib.error, NotImplementedError, RuntimeError)


# What a write that ran out of room fails with: the file system is full (ENOSPC), the user's quota
# is spent (EDQUOT), or the file passed the process's file-size limit (EFBIG: RLIMIT_FSIZE, ``ulimit
# -f``; Python ignores SIGXFSZ, so the write fails instead of killing the process) or the largest
# file its file system holds.
NO_ROOM = tuple(code for code in (errno.ENOSPC, getattr(errno, "EDQUOT", None), errno.EFBIG) if code is not None)


@contextlib.contextmanager
def atomic_output(path, size: int | None = None):
    """Context manager for writing ``path`` atomically.

    Yields the path of a temporary file in the same folder (``.{name}.tmp-{pid}-{random}{suffix}``;
    the destination's suffix is kept for libraries that look at it). When the block ends normally
    the temporary is flushed to the disk (:func:`fsync_file`: whoever wrote it, shgrid or a library
    given the path), replaces ``path`` (``os.replace``, atomic on one file system) and the folder is
    flushed (:func:`fsync_folder`), so that the new name survives a power loss too; when the block
    raises, the temporary is removed, any previous ``path`` is left as it was and the exception
    propagates, as one :class:`OutOfSpaceError` line where the write ran out of room
    (:func:`no_room_errno`, :func:`out_of_space`).

    Parameters
    ----------
    path : str or os.PathLike
        The file to write; its folder must exist.
    size : int, optional
        About how many bytes the file will take, for the message when there is no room for it
        (without it, the message gives the bytes written when the write failed).

    Raises
    ------
    OutOfSpaceError
        The disk, the quota or the file-size limit had no room for the file (also when a library
        that wrote it reported that its own way, or wrote a file cut at the file-size limit).
    ShgridError
        The folder does not exist, ``path`` is a folder, or the write, flush or final rename fails.
    """
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise ShgridError(f"{path}: output folder {folder} does not exist; create it first or choose another path")
    if os.path.isdir(path):
        raise ShgridError(f"{path}: is a folder; give the path of a file to write")
    name = os.path.basename(path)
    suffix = os.path.splitext(name)[1]
    tmp = os.path.join(folder, f".{name}.tmp-{os.getpid()}-{secrets.token_hex(4)}{suffix}")
    try:
        yield tmp
        if os.path.exists(tmp):  # a writer that wrote nothing fails at the rename, with its message
            limit = fsize_limit()
            if limit is not None and os.path.getsize(tmp) >= limit:
                # A library that swallowed its EFBIG (VTK logs it) leaves a file cut at the limit.
                raise OSError(errno.EFBIG, os.strerror(errno.EFBIG), tmp)
            fsync_file(tmp)
        try:
            os.replace(tmp, path)
        except OSError as e:
            if e.errno in NO_ROOM:
                raise
            raise ShgridError(
                f"{path}: cannot replace the file ({e.strerror or e}); check the folder's permissions"
            ) from None
        fsync_folder(folder)
    except OutOfSpaceError:
        raise  # another file's (an atomic_output inside this one): its line names it
    except Exception as e:
        written = _size_or_none(tmp)
        code = no_room_errno(e, tmp)
        if code is not None:
            raise out_of_space(path, code, size, written) from None
        if isinstance(e, OSError):
            raise ShgridError(f"{path}: cannot write ({e.strerror or e}); check the folder's permissions and "
                              "free space") from None
        raise
    finally:
        # After a successful replace the temporary is gone; otherwise remove what is left of it.
        with contextlib.suppress(OSError):
            os.remove(tmp)


def _size_or_none(path) -> int | None:
    try:
        return os.path.getsize(path)
    except OSError:
        return None


def fsize_limit() -> int | None:
    """This process's file-size limit in bytes (``RLIMIT_FSIZE``, ``ulimit -f``), None when unlimited."""
    try:
        import resource
    except ImportError:  # Windows: no such limit
        return None
    soft = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
    return None if soft == resource.RLIM_INFINITY else soft


def no_room_errno(error: BaseException, tmp=None) -> int | None:
    """ENOSPC, EDQUOT or EFBIG when ``error`` comes from a write that ran out of room, else None.

    Writers report it their own ways: an OSError with the errno (Python's files), a short write
    without one (``numpy.ndarray.tofile``: "N requested and M written"), a message that ends in the
    system's text (OpenEXR: "Failed to write pixel data ... File too large."). So: the errno
    anywhere in the chain of exceptions, else the system's message for one of them, else one byte
    appended to the half-written temporary ``tmp`` (about to be removed) failing the same way.
    """
    seen = set()
    e = error
    while e is not None and id(e) not in seen:
        seen.add(id(e))
        if isinstance(e, OSError) and e.errno in NO_ROOM:
            return e.errno
        text = str(e).lower()
        for code in NO_ROOM:
            if os.strerror(code).lower() in text:
                return code
        e = e.__cause__ or e.__context__
    if tmp is None or not os.path.isfile(tmp):
        return None
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_APPEND)
    except OSError:
        return None
    try:
        os.write(fd, b"\0")
    except OSError as probe:
        return probe.errno if probe.errno in NO_ROOM else None
    finally:
        os.close(fd)
    return None


def format_bytes(n: int) -> str:
    """``"49,280 bytes (48.1 KiB)"``: the exact count, and a rounded one past a KiB."""
    n = int(n)
    for unit, scale in (("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if n >= scale:
            return f"{n:,} bytes ({n / scale:.1f} {unit})"
    return f"{n:,} bytes"


def free_bytes(folder) -> int | None:
    """Free bytes on the file system of ``folder`` for this user (``shutil.disk_usage``), None when unknown."""
    try:
        return shutil.disk_usage(folder).free
    except OSError:
        return None


def out_of_space(path, code: int, size: int | None = None, written: int | None = None) -> OutOfSpaceError:
    """The one line for output ``path`` that had no room: the disk was full (ENOSPC), the quota spent
    (EDQUOT) or the file-size limit reached (EFBIG, ``code``); ``size`` is about what the file needs,
    ``written`` the bytes written when it failed (used when ``size`` is unknown)."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    if size:
        need = f"it needs about {format_bytes(max(size, written or 0))}"
    elif written:
        need = f"it needs more than the {format_bytes(written)} written when the write failed"
    else:
        need = "it needs more room than there was"
    free = free_bytes(folder)
    free_text = "" if free is None else f"{format_bytes(free)} are free on its file system"
    if code == errno.EFBIG:
        limit = fsize_limit()
        if limit is not None:
            return OutOfSpaceError(path, "file too large for this process's file-size limit",
                                   f"{need} and the limit (ulimit -f) is {format_bytes(limit)}",
                                   "raise the limit (ulimit -f unlimited)")
        return OutOfSpaceError(path, "file too large for its file system", need,
                               "write it to a file system that takes larger files")
    if code == errno.ENOSPC:
        return OutOfSpaceError(path, "no space left on the device", f"{need}{' and ' if free_text else ''}{free_text}",
                               f"free space in {folder} (or write the file elsewhere)")
    return OutOfSpaceError(path, "disk quota exceeded",
                           f"{need}, more than the quota leaves{f', while {free_text}' if free_text else ''}",
                           "free space within your quota or have it raised")


def fsync_file(path) -> None:
    """Flush a finished file's bytes to the disk (``os.fsync``), whoever wrote them.

    Windows flushes only through a handle opened for writing, hence ``O_RDWR`` there."""
    fd = os.open(path, os.O_RDWR if os.name == "nt" else os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


# A folder that cannot be flushed: not openable as a file (Windows), or a file system that does not
# flush folders (some network and FUSE ones answer EINVAL or ENOTSUP).
_FOLDER_FSYNC_UNSUPPORTED = {errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EBADF, errno.EACCES, errno.EPERM,
                             errno.EISDIR}


def fsync_folder(folder) -> None:
    """Flush a folder's entries (a new or renamed name in it) to the disk.

    Where a folder cannot be opened (Windows) or its file system does not flush folders, nothing
    is done: there the rename is as durable as the file system makes it (NTFS journals it)."""
    if os.name == "nt":
        return
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError as e:
        if e.errno in _FOLDER_FSYNC_UNSUPPORTED:
            return
        raise
    try:
        os.fsync(fd)
    except OSError as e:
        if e.errno not in _FOLDER_FSYNC_UNSUPPORTED:
            raise
    finally:
        os.close(fd)


def sha256_file(path) -> tuple[str, int]:
    """(SHA-256 hex digest, size in bytes) of a file's contents."""
    h, size = hashlib.sha256(), 0
    with open(path, "rb") as f:
        while chunk := f.read(1 << 20):
            h.update(chunk)
            size += len(chunk)
    return h.hexdigest(), size


def _suffix(path, allowed) -> str:
    suffix = Path(path).suffix.lower()
    if suffix not in allowed:
        raise ShgridError(f"{path}: unknown output type {suffix or '(none)'!r}; use one of {', '.join(allowed)}")
    return suffix


def check_output_path(path, allowed=ARRAY_SUFFIXES, *, force=True) -> None:
    """Refuse an output path before any work is done: wrong suffix, missing folder, or (with
    ``force=False``) a file that is already there (:func:`check_new_output`)."""
    _suffix(path, allowed)
    folder = os.path.dirname(os.path.abspath(path))
    if os.path.exists(folder) and not os.path.isdir(folder):
        raise ShgridError(f"{path}: {folder} is a file, not a folder; choose another output path")
    if not os.path.isdir(folder):
        raise ShgridError(f"{path}: output folder {folder} does not exist; create it first or choose another path")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ShgridError(f"{path}: output folder {folder} is not writable; fix its permissions or choose another path")
    if os.path.isdir(path):
        raise ShgridError(f"{path}: is a folder; give the path of a file to write")
    check_new_output(path, force)


def check_new_output(path, force=False) -> None:
    """Refuse to replace an existing file unless ``force`` (the CLI's ``--force``).

    The command line keeps what is already there: every command that writes a file calls this
    (through ``shgrid.cli``) before any work is done. The Python API replaces files, as NumPy does,
    so library callers of :func:`check_output_path` get ``force=True`` unless they ask otherwise.
    Folders are left to the writers, which refuse them with their own message.
    """
    path = os.fspath(path)
    if not force and os.path.lexists(path) and not os.path.isdir(path):
        raise ShgridError(f"{path}: already exists; pass --force to replace it")


def save_arrays(path, main: np.ndarray, key: str, columns=None, extra: dict | None = None) -> None:
    """Write ``main`` atomically as .npy (alone), .npz (``key`` plus ``extra`` arrays), .json or .csv.

    ``columns`` names the last axis for .csv (rows are the flattened leading axes) and is used as
    the JSON field names where given; ``extra`` holds further arrays/values for .npz and .json.
    """
    suffix = _suffix(path, ARRAY_SUFFIXES)
    extra = extra or {}
    values = np.asarray(main).size + sum(np.asarray(v).size for v in extra.values())
    # .npy/.npz: the arrays and their headers; text: about 24 (JSON) or 16 (CSV) characters a number.
    per_value = {".json": 24, ".csv": 16}.get(suffix)
    size = (values * per_value if per_value else
            np.asarray(main).nbytes + sum(np.asarray(v).nbytes for v in extra.values())) + 128 * (1 + len(extra))
    with atomic_output(path, size) as tmp:
        if suffix == ".npy":
            with open(tmp, "wb") as f:
                np.save(f, main)
        elif suffix == ".npz":
            with open(tmp, "wb") as f:
                np.savez(f, **{key: main}, **{k: np.asarray(v) for k, v in extra.items()})
        elif suffix == ".json":
            doc = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in extra.items()}
            doc[key] = np.asarray(main, dtype=np.float64).tolist()
            with open(tmp, "w") as f:
                json.dump(doc, f, indent=1)
                f.write("\n")
        else:
            flat = np.asarray(main).reshape(-1, main.shape[-1])
            header = ",".join(columns) if columns else ",".join(f"c{i}" for i in range(flat.shape[1]))
            np.savetxt(tmp, flat, delimiter=",", header=header, comments="", fmt="%.9g")


def load_array(path, key: str | None = None, what: str = "array") -> np.ndarray:
    """Read an array from .npy or .npz (``key``, or the only array), never unpickling anything."""
    path = os.fspath(path)
    suffix = Path(path).suffix.lower()
    if suffix not in (".npy", ".npz"):
        raise ShgridError(f"{path}: {what} must be a .npy or .npz file, got {suffix or 'no suffix'!r}")
    try:
        data = np.load(path, allow_pickle=False)
        if isinstance(data, np.ndarray):
            return data
        with data:  # an .npz reads its members lazily: a damaged one fails here, not at np.load
            names = list(data.keys())
            if key is not None and key in names:
                return data[key]
            if key is None and len(names) == 1:
                return data[names[0]]
    except FileNotFoundError:
        raise ShgridError(f"{path}: no such file; check the path") from None
    except NPZ_ERRORS as e:
        msg = " ".join(str(e).split())[:160]
        raise ShgridError(f"{path}: not a readable NumPy {suffix} file ({msg}); write it with numpy.save") from None
    raise ShgridError(f"{path}: no array {key!r} in the .npz (arrays: {', '.join(names) or 'none'})")
