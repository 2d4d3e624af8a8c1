"""Streamed queries: points read from a file a chunk at a time, results written as they come.

``shgrid query`` runs :func:`query_file`: a ``.npy`` (N, 6) is read by file offset (never mapped
whole, so memory holds one chunk whatever N is), a ``.csv`` (header ``px,py,pz,nx,ny,nz``) a chunk
of lines at a time, an ``.npz`` (its ``points`` or only array) in memory. The results go to a
``.npy`` (N, 3) float32, whose header is written first for the known N, or to a ``.csv`` (header
``r,g,b``), chunk after chunk, inside :func:`shgrid.core.fileio.atomic_output`: a failed or
interrupted query leaves no partial file and any previous output as it was.
"""

from __future__ import annotations

import io
import itertools
import os
from pathlib import Path

import numpy as np

from ..core.errors import ShgridError
from ..core.fileio import atomic_output, load_array
from ..core.progress import progress as progress_bar
from .options import QueryOptions
from .query import QUERY_CHUNK, check_chunk, chunk_query

CSV_HEADER = ["px", "py", "pz", "nx", "ny", "nz"]
OUTPUT_COLUMNS = ["r", "g", "b"]


def _shape_error(path, shape, dtype) -> ShgridError:
    return ShgridError(f"{path}: points have shape {shape} and dtype {dtype}, expected (N, 6) numbers: "
                       "px, py, pz, nx, ny, nz per row")


class NpyPoints:
    """Points of a ``.npy`` (N, 6), read a chunk at a time by file offset.

    The header is checked when opened: shape, a numeric dtype, and a file long enough for it (a
    truncated file is refused before any work).
    """

    def __init__(self, path):
        self.path = os.fspath(path)
        try:
            with open(self.path, "rb") as f:
                version = np.lib.format.read_magic(f)
                if version == (1, 0):
                    shape, fortran, dtype = np.lib.format.read_array_header_1_0(f)
                else:
                    shape, fortran, dtype = np.lib.format.read_array_header_2_0(f)
                self.offset = f.tell()
            size = os.path.getsize(self.path)
        except FileNotFoundError:
            raise ShgridError(f"{self.path}: no such file; check the path") from None
        except (ValueError, OSError, EOFError) as e:
            msg = " ".join(str(e).split())[:160]
            raise ShgridError(f"{self.path}: not a readable NumPy .npy file ({msg}); write it with numpy.save") from None
        if len(shape) != 2 or shape[1] != 6 or dtype.hasobject or not np.issubdtype(dtype, np.number):
            raise _shape_error(self.path, shape, dtype)
        self.count, self.dtype, self.fortran = int(shape[0]), dtype, bool(fortran)
        need = self.offset + self.count * 6 * dtype.itemsize
        if size < need:
            raise ShgridError(f"{self.path}: truncated: {size} bytes, its header promises {need} "
                              f"({self.count} x 6 {dtype}); write it again")

    def chunks(self, chunk: int):
        """(first row, (m, 6) array) for consecutive chunks of ``chunk`` rows."""
        if self.fortran:  # column-major: rows are strided, read through a map (pages are file cache)
            data = np.load(self.path, mmap_mode="r", allow_pickle=False)
            for start in range(0, self.count, chunk):
                yield start, np.array(data[start:start + chunk])
            return
        row = 6 * self.dtype.itemsize
        with open(self.path, "rb") as f:
            for start in range(0, self.count, chunk):
                m = min(chunk, self.count - start)
                f.seek(self.offset + start * row)
                block = np.fromfile(f, dtype=self.dtype, count=6 * m)
                if block.size != 6 * m:  # the file shrank while being read
                    raise ShgridError(f"{self.path}: truncated at row {start + block.size // 6}; write it again")
                yield start, block.reshape(m, 6)


class CsvPoints:
    """Points of a ``.csv`` with header ``px,py,pz,nx,ny,nz``, parsed a chunk of lines at a time.

    The rows are counted in a first pass (a ``.npy`` output needs N up front); blank lines are
    skipped; a bad row is refused naming its line.
    """

    def __init__(self, path):
        self.path = os.fspath(path)
        try:
            with open(self.path) as f:
                header = f.readline().strip().replace(" ", "").split(",")
                self.count = sum(1 for line in f if line.strip())
        except FileNotFoundError:
            raise ShgridError(f"{self.path}: no such file; check the path") from None
        except (OSError, UnicodeDecodeError) as e:
            raise ShgridError(f"{self.path}: cannot read the file ({e})") from None
        if header != CSV_HEADER:
            raise ShgridError(f"{self.path}: CSV header is {','.join(header)!r}, expected 'px,py,pz,nx,ny,nz'")

    def chunks(self, chunk: int):
        """(first row, (m, 6) float64) for consecutive chunks of ``chunk`` rows."""
        with open(self.path) as f:
            f.readline()
            line_no, row = 1, 0  # lines read so far (the header is line 1), rows yielded
            while True:
                raw = list(itertools.islice(f, chunk))
                if not raw:
                    return
                lines = [(line_no + 1 + k, text) for k, text in enumerate(raw) if text.strip()]
                line_no += len(raw)
                while len(lines) < chunk:  # blank lines: top the chunk up
                    more = list(itertools.islice(f, chunk - len(lines)))
                    if not more:
                        break
                    lines += [(line_no + 1 + k, text) for k, text in enumerate(more) if text.strip()]
                    line_no += len(more)
                if not lines:
                    continue
                yield row, self.parse(lines)
                row += len(lines)

    def parse(self, lines) -> np.ndarray:
        try:
            pts = np.loadtxt([text for _, text in lines], delimiter=",", ndmin=2, dtype=np.float64)
            if pts.shape == (len(lines), 6):
                return pts
        except ValueError:
            pass
        for number, text in lines:  # name the first bad line
            try:
                values = np.loadtxt([text], delimiter=",", ndmin=2, dtype=np.float64)
            except ValueError:
                values = None
            if values is None or values.shape != (1, 6):
                raise ShgridError(f"{self.path}: not a table of numbers: line {number}, {text.strip()[:80]!r}, "
                                  "is not 6 numbers px,py,pz,nx,ny,nz")
        raise ShgridError(f"{self.path}: not a table of 6 numbers per row")  # pragma: no cover - found above


class ArrayPoints:
    """Points already in memory (an ``.npz``'s array, or one given), served in chunks."""

    def __init__(self, points, path="points"):
        self.path = os.fspath(path)
        pts = np.asarray(points)
        if pts.ndim != 2 or pts.shape[1] != 6 or not np.issubdtype(pts.dtype, np.number):
            raise _shape_error(self.path, pts.shape, pts.dtype)
        self.points, self.count = pts, len(pts)

    def chunks(self, chunk: int):
        for start in range(0, self.count, chunk):
            yield start, self.points[start:start + chunk]


def open_points(path):
    """The reader of a points file by its suffix: :class:`NpyPoints`, :class:`CsvPoints` or (``.npz``)
    :class:`ArrayPoints`."""
    suffix = Path(path).suffix.lower()
    if suffix == ".csv":
        return CsvPoints(path)
    if suffix == ".npy":
        return NpyPoints(path)
    return ArrayPoints(load_array(path, key="points", what="points"), path)


class NpyWriter:
    """A ``.npy`` (count, 3) float32 written chunk after chunk: header first, for the known count."""

    def __init__(self, f, count: int):
        self.f, self.written = f, 0
        f.write(self.header(count))

    @staticmethod
    def header(count: int) -> bytes:
        buf = io.BytesIO()
        np.lib.format.write_array_header_1_0(buf, {"descr": np.lib.format.dtype_to_descr(np.dtype("<f4")),
                                                   "fortran_order": False, "shape": (count, 3)})
        return buf.getvalue()

    @classmethod
    def size(cls, count: int) -> int:
        """The file's bytes: the header and count x 3 float32."""
        return len(cls.header(count)) + 12 * count

    def write(self, values: np.ndarray) -> None:
        self.f.write(np.ascontiguousarray(values, dtype="<f4").tobytes())
        self.written += len(values)


class CsvWriter:
    """A ``.csv`` with header ``r,g,b``, rows appended chunk after chunk (as ``save_arrays`` writes them)."""

    def __init__(self, f, count: int):
        self.f, self.written = f, 0
        f.write((",".join(OUTPUT_COLUMNS) + "\n").encode())

    @staticmethod
    def size(count: int) -> int:
        """About the file's bytes: the header and rows of three ``%.9g`` numbers (~14 bytes each)."""
        return len(",".join(OUTPUT_COLUMNS)) + 1 + 42 * count

    def write(self, values: np.ndarray) -> None:
        if len(values):
            np.savetxt(self.f, np.asarray(values, np.float32), delimiter=",", fmt="%.9g")
        self.written += len(values)


def query_file(volume, points_path, out_path, options: QueryOptions | None = None, *, chunk: int = QUERY_CHUNK,
               reorder: bool = True, progress: bool = False, reference: bool = False) -> tuple[int, int]:
    """Query ``volume`` at the points of a file and write the results as they come.

    Parameters
    ----------
    volume : ProbeVolume
    points_path : path
        ``.npy`` (N, 6) or ``.npz`` (its ``points``): position, normal per row; or ``.csv`` with
        header ``px,py,pz,nx,ny,nz``.
    out_path : path
        ``.npy`` (N, 3) float32 or ``.csv`` (header ``r,g,b``), written atomically.
    options : QueryOptions, optional
        The query (one albedo for all points: per-point albedo needs ``ProbeVolume.irradiance``).
    chunk : int
        Points read, answered and written at a time: what bounds memory.
    reorder, progress, reference
        As ``ProbeVolume.irradiance``.

    Returns
    -------
    (points, points outside the box)
    """
    check_chunk(chunk)
    suffix = Path(out_path).suffix.lower()
    if suffix not in (".npy", ".csv"):
        raise ShgridError(f"{out_path}: unknown output type {suffix or '(none)'!r}; use one of .npy, .csv")
    opts = options or QueryOptions()
    if opts.albedo is not None and np.ndim(opts.albedo) != 1:
        raise ShgridError("a streamed query takes one albedo (R, G, B) for all points")
    points = open_points(points_path)
    count = points.count
    factor = opts.albedo_factor(count)
    opts = opts.resolve(volume)
    chunk = int(min(chunk, max(count, 1)))
    run = chunk_query(volume, opts, reference, reorder, chunk)
    values = np.empty((chunk, 3), np.float64 if reference else np.float32)
    outside = 0
    bar = progress_bar(total=count, desc="query", unit="point", min_items=0) if progress else None
    try:
        kind = NpyWriter if suffix == ".npy" else CsvWriter
        with atomic_output(out_path, kind.size(count)) as tmp, open(tmp, "wb") as f:
            writer = kind(f, count)
            for start, pts in points.chunks(chunk):
                m = len(pts)
                e = values[:m]
                try:
                    outside += run(pts[:, :3], pts[:, 3:], e, start)
                except ShgridError as err:
                    raise ShgridError(f"{points.path}: {err}") from None
                if factor is not None:
                    np.multiply(e, factor, out=e)
                writer.write(e)
                if bar is not None:
                    bar.update(m)
            if writer.written != count:
                raise ShgridError(f"{points.path}: {writer.written} rows read, {count} expected; the file "
                                  "changed while being read")
    finally:
        if bar is not None:
            bar.close()
    return count, outside
