"""The checkpoint store: a folder of finished bricks, so that an interrupted bake resumes.

Every brick file is written atomically and durably (``shgrid.core.fileio.atomic_output``); once it
is in place its SHA-256 and size go into the manifest, itself rewritten atomically and durably. The
manifest also names the bake (scene hash, settings, grid, brick size), so that ``--resume``
refuses another bake's checkpoint, and every brick a resumed bake reuses is checked against it: a
brick that is missing, short, corrupt or not recorded is baked again, with one warning naming it.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import warnings

import numpy as np

from ..core.errors import ShgridError, ShgridWarning
from ..core.fileio import NO_ROOM, atomic_output, fsync_folder, out_of_space, sha256_file

MANIFEST = "manifest.json"
BRICKS = "bricks"  # the manifest's record of finished brick files: name -> {"sha256", "bytes"}
CAPTURE_ARRAYS = ("total", "indirect", "second", "halves", "halves_second", "backface")  # of capture_brick


class Store:
    """A folder of finished bricks: ``manifest.json``, ``capture_BRICK.npz`` + ``rays_BRICK.npy``
    and ``bounce_PASS_BRICK.npy``, each written atomically; a brick is done once its file is in
    place and recorded with its checksum in the manifest.

    Also where the rays live between passes, so memory stays bounded by the brick size."""

    def __init__(self, path: str, manifest: dict, resume: bool, temporary: bool):
        self.path, self.temporary = path, temporary
        self.manifest = {**manifest, BRICKS: {}}
        self.verified = set()  # files checked against the manifest in this run, or written by it
        mpath = self._file(MANIFEST)
        if os.path.isdir(path) and os.path.exists(mpath) and not temporary:
            if not resume:
                raise ShgridError(f"{path}: an interrupted bake's checkpoint is here; pass --resume to continue it, "
                                  "or --force to start over")
            try:
                with open(mpath) as f:
                    old = json.load(f)
                if not isinstance(old, dict) or not isinstance(old.get(BRICKS, {}), dict):
                    raise ValueError("not a JSON object with a bricks table")
            except (OSError, ValueError) as e:
                raise ShgridError(f"{mpath}: unreadable checkpoint manifest ({e}); delete {path} or pass --force") from None
            bricks = old.pop(BRICKS, {})
            if old != manifest:
                changed = sorted(k for k in set(old) | set(manifest) if old.get(k) != manifest.get(k))
                raise ShgridError(f"{path}: the checkpoint is of another bake ({', '.join(changed)} differ); "
                                  "pass --force to start over")
            self.manifest[BRICKS] = bricks
        else:
            parent_new = not os.path.isdir(path)
            try:
                os.makedirs(path, exist_ok=True)
                if parent_new:
                    fsync_folder(os.path.dirname(os.path.abspath(path)))  # the new folder's name, too
            except OSError as e:
                if e.errno in NO_ROOM:
                    raise out_of_space(path, e.errno) from None
                raise ShgridError(f"{path}: cannot create the checkpoint folder ({e.strerror or e}); check the "
                                  "folder's permissions") from None
            self._write_manifest()

    def _file(self, name):
        return os.path.join(self.path, name)

    def _write_manifest(self):
        text = json.dumps(self.manifest, indent=1, sort_keys=True)
        with atomic_output(self._file(MANIFEST), len(text)) as tmp, open(tmp, "w") as f:
            f.write(text)

    def _commit(self, name, write, size=None):
        """Write brick file ``name`` atomically with ``write(file)`` (about ``size`` bytes), then
        record its checksum.

        A brick is done only once both are on the disk. Where there is no room for the brick, the
        manifest is as it was; where there is none for the manifest after it (the old manifest is
        kept whole, by :func:`atomic_output`), the brick file is removed again, so the checkpoint
        holds only recorded bricks and a resumed bake redoes this one without a warning."""
        path = self._file(name)
        with atomic_output(path, size) as tmp:
            with open(tmp, "wb") as f:
                write(f)
            digest, nbytes = sha256_file(tmp)
        self.manifest[BRICKS][name] = {"sha256": digest, "bytes": nbytes}
        try:
            self._write_manifest()
        except BaseException:
            del self.manifest[BRICKS][name]
            with contextlib.suppress(OSError):
                os.remove(path)
            raise
        self.verified.add(name)

    def _problem(self, name) -> str | None:
        """Why brick file ``name`` cannot be reused, or None when it matches the manifest."""
        path = self._file(name)
        entry = self.manifest[BRICKS].get(name)
        exists = os.path.isfile(path)
        if not isinstance(entry, dict):
            return "is not recorded in the checkpoint's manifest" if exists else None
        if not exists:
            return "is missing"
        try:
            digest, size = sha256_file(path)
        except OSError as e:
            return f"is unreadable ({e.strerror or e})"
        if size != entry.get("bytes"):
            return "is empty" if size == 0 else f"is {size} bytes long where {entry.get('bytes')} were written"
        if digest != entry.get("sha256"):
            return "is corrupt (its SHA-256 differs from the manifest's)"
        return ""

    def has(self, name) -> bool:
        """Whether brick file ``name`` is done and intact. A file that is there but does not match
        the manifest (or a recorded one that is missing) is dropped, with one warning naming it, so
        that the brick is baked again."""
        if name in self.verified:
            return True
        why = self._problem(name)
        if why == "":
            self.verified.add(name)
            return True
        if why is not None:
            self.discard(name, why)
        return False

    def discard(self, name, why=None):
        """Drop brick file ``name`` so that it is baked again: one warning saying ``why``, none
        without (a sound file dropped with its damaged partner)."""
        path = self._file(name)
        if why is not None:
            warnings.warn(f"{path}: checkpoint brick {why}; baking it again", ShgridWarning, stacklevel=3)
        try:
            os.remove(path)
        except FileNotFoundError:
            pass
        except OSError as e:
            raise ShgridError(f"{path}: cannot remove a damaged checkpoint brick ({e.strerror or e}); "
                              f"delete it or pass --force") from None
        if self.manifest[BRICKS].pop(name, None) is not None:
            self._write_manifest()
        self.verified.discard(name)

    def save_array(self, name, array):
        self._commit(name, lambda f: np.save(f, array), array.nbytes + 128)

    def load_array(self, name, mmap=False):
        return np.load(self._file(name), mmap_mode="r" if mmap else None, allow_pickle=False)

    def has_capture(self, i) -> bool:
        """Whether capture brick ``i`` (its capture and its rays) is done and intact."""
        rays, cap = f"rays_{i:05d}.npy", f"capture_{i:05d}.npz"
        ok_cap = self.has(cap)  # both checked: each damaged file warns once
        ok_rays = self.has(rays)
        if ok_cap and not ok_rays:
            self.discard(cap)  # the brick is baked again whole
        return ok_cap and ok_rays

    def save_capture(self, i, cap):
        self.save_array(f"rays_{i:05d}.npy", cap["rays"])  # first: the .npz marks the brick done
        arrays = {k: cap[k] for k in CAPTURE_ARRAYS}
        if cap["visibility"] is not None:
            arrays["visibility"] = cap["visibility"]
        arrays["front_hits"] = np.array(cap["front_hits"])
        arrays["gather_hits"] = np.array(cap["gather_hits"])
        arrays["map_probes"] = np.array(sorted(cap["maps"]), np.int64)
        arrays["maps"] = np.array([cap["maps"][p] for p in sorted(cap["maps"])], np.float32)
        arrays["maps_second"] = np.array([cap["maps_second"][p] for p in sorted(cap["maps"])], np.float32)
        size = sum(np.asarray(a).nbytes + 256 for a in arrays.values())  # members and their headers
        self._commit(f"capture_{i:05d}.npz", lambda f: np.savez(f, **arrays), size)

    def load_capture(self, i):
        with np.load(self._file(f"capture_{i:05d}.npz"), allow_pickle=False) as d:
            cap = {k: d[k] for k in CAPTURE_ARRAYS}
            cap["visibility"] = d["visibility"] if "visibility" in d.files else None
            cap["front_hits"] = int(d["front_hits"])
            cap["gather_hits"] = int(d["gather_hits"])
            cap["maps"] = {int(p): m for p, m in zip(d["map_probes"], d["maps"])}
            cap["maps_second"] = {int(p): m for p, m in zip(d["map_probes"], d["maps_second"])}
        return cap

    def remove(self):
        shutil.rmtree(self.path, ignore_errors=True)
