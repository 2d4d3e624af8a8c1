"""One bake per output: a lock file beside the checkpoint folder (``CHECKPOINT.lock``).

The lock is created atomically (``O_CREAT | O_EXCL``) and holds the baking process's id, its host
name and when it started (JSON). A second bake of the same output or checkpoint is refused at once.
A lock whose process is gone from this host is stale (a killed bake, a power loss) and is taken
over with a warning; a lock from another host is respected (its process cannot be seen from here)
unless the caller forces it (the CLI's ``--force``). Locks are re-entrant within a process: the CLI
takes the lock before it touches the output, and ``bake`` takes the same one again.
"""

from __future__ import annotations

import contextlib
import json
import os
import secrets
import socket
import time
import warnings

from ..core.errors import ShgridError, ShgridWarning
from ..core.fileio import NO_ROOM, fsync_folder, no_room_errno, out_of_space

# A lock file that cannot be read yet may be one a bake is writing this instant; older than this,
# it is what a crash between its creation and its first write left.
UNREADABLE_GRACE_S = 10.0

_held: dict[str, int] = {}  # lock paths this process holds -> nesting depth


def lock_path(checkpoint: str) -> str:
    """The lock of the bake writing ``checkpoint`` (and, from the CLI, the volume it belongs to)."""
    return os.path.abspath(os.fspath(checkpoint)).rstrip(os.sep) + ".lock"


def _read(path):
    """The lock's record, or None where it is unreadable (half-written, not ours)."""
    try:
        with open(path) as f:
            rec = json.load(f)
        if isinstance(rec, dict) and isinstance(rec.get("pid"), int) and isinstance(rec.get("host"), str):
            return rec
    except (OSError, ValueError):
        pass
    return None


def _alive(pid: int) -> bool:
    """Whether process ``pid`` runs on this host. Windows cannot ask without risk (its os.kill
    terminates), so there every process counts as running."""
    if os.name == "nt":
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def _create(path) -> bool:
    """Create the lock file with this process's record; False if one is already there."""
    try:
        fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
    except FileExistsError:
        return False
    except OSError as e:
        if e.errno in NO_ROOM:
            raise out_of_space(path, e.errno) from None
        raise ShgridError(f"{path}: cannot create the bake's lock file ({e.strerror or e}); "
                          "check the folder's permissions") from None
    rec = {"pid": os.getpid(), "host": socket.gethostname(), "started": time.strftime("%Y-%m-%d %H:%M:%S")}
    text = json.dumps(rec)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        fsync_folder(os.path.dirname(path))
    except OSError as e:
        # No lock half-written (an empty lock holds other bakes off for UNREADABLE_GRACE_S).
        with contextlib.suppress(OSError):
            os.remove(path)
        code = no_room_errno(e)
        if code is not None:
            raise out_of_space(path, code, len(text)) from None
        raise ShgridError(f"{path}: cannot write the bake's lock file ({e.strerror or e}); "
                          "check the folder's permissions") from None
    return True


def _take_over(path, seen) -> bool:
    """Remove the stale lock ``seen`` was read from, unless another bake replaced it meanwhile."""
    aside = f"{path}.stale-{os.getpid()}-{secrets.token_hex(4)}"
    try:
        os.rename(path, aside)  # of two bakes taking over, one wins this rename
    except FileNotFoundError:
        return True  # already removed by another: race for the new one
    if _read(aside) != seen:  # a live lock created since we read it: put it back
        with contextlib.suppress(OSError):
            os.link(aside, path)
        os.remove(aside)
        return False
    os.remove(aside)
    return True


def _refusal(path, what, rec, why) -> ShgridError:
    who = f"process {rec['pid']} on {rec['host']}, since {rec.get('started', '?')}" if rec else "no readable record"
    return ShgridError(f"{what}: another bake is writing it ({who}; lock {path}); {why}")


def _acquire(path, what, force):
    for _ in range(3):
        if _create(path):
            return
        rec = _read(path)
        here = socket.gethostname()
        if rec is None:
            try:
                age = time.time() - os.stat(path).st_mtime
            except FileNotFoundError:
                continue
            if age < UNREADABLE_GRACE_S and not force:
                raise _refusal(path, what, rec, "wait for it, or pass --force if no bake is running")
            why = "an unreadable lock, left by a crash while it was written"
        elif rec["host"] == here and rec["pid"] == os.getpid():
            why = "a lock with this process's id, left by an earlier process"  # this process holds none
        elif rec["host"] == here and not _alive(rec["pid"]):
            why = f"the lock of a bake that is gone (process {rec['pid']} on this host)"
        elif rec["host"] != here and force:
            why = f"the lock of host {rec['host']} (process {rec['pid']}), as --force asks"
        elif rec["host"] != here:
            raise _refusal(path, what, rec, "if that bake is gone, pass --force to take its lock over")
        elif force and os.name == "nt":
            why = f"the lock of process {rec['pid']}, as --force asks"
        else:
            raise _refusal(path, what, rec, f"wait for it to finish, or stop process {rec['pid']}")
        if _take_over(path, rec):
            warnings.warn(f"{path}: taking over {why}; its finished bricks can be resumed", ShgridWarning,
                          stacklevel=4)
    if not _create(path):
        raise _refusal(path, what, _read(path), "wait for it to finish")


@contextlib.contextmanager
def bake_lock(checkpoint, what=None, force=False):
    """Hold the lock of the bake writing ``checkpoint`` for the block (re-entrant in a process).

    ``what`` names the output in the refusal (default the checkpoint); ``force`` takes over a lock
    held on another host (or, on Windows, any lock whose process cannot be checked).

    Raises
    ------
    ShgridError
        Another bake holds the lock (the message names its process and host).

    Warns
    -----
    ShgridWarning
        A stale lock (its process gone from this host, or forced) was taken over.
    """
    path = lock_path(checkpoint)
    if path in _held:
        _held[path] += 1
    else:
        _acquire(path, what or os.fspath(checkpoint), force)
        _held[path] = 1
    try:
        yield path
    finally:
        _held[path] -= 1
        if not _held[path]:
            del _held[path]
            rec = _read(path)
            if rec is not None and (rec["pid"], rec["host"]) == (os.getpid(), socket.gethostname()):
                os.remove(path)  # not one a forced bake has taken over since
