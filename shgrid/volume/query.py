"""Irradiance queries of a probe volume: the host side of ``kernels/query.cl``.

:func:`query_volume` checks the points, builds and resolves the :class:`~shgrid.volume.options.QueryOptions`,
and runs the float64 mirror (:mod:`shgrid.reference.query`) or the kernels, in chunks of
:data:`QUERY_CHUNK` points (any input length, memory bounded by the chunk); the quantity's albedo is
applied last. The kernels visit each chunk's points bucket by bucket (a counting sort in
``kernels/query.cl``, :func:`query_order`) so that neighbours share cached probes, write the
results in that order, and gather each back to its point's own index: the order of the input is
kept, and no bit changes. Queries that trace the level
(leak ``trace``, exact direct light) run ``kernels/query_scene.cl`` (:mod:`shgrid.volume.query_scene`,
mirror :mod:`shgrid.reference.query_scene`) with the same arguments and then the scene's, the others
``query``.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import weakref

import numpy as np

from ..core import cl, sh
from ..core.progress import progress as progress_bar
from ..core.errors import ShgridError
from ..core.grid import Grid
from ..projection.irradiance import check_normals
from ..reference.query import bucket_keys, query as reference_query
from ..reference.query_scene import query_scene as reference_query_scene
from . import query_scene, record
from .options import LEAK_MODES, QueryOptions

QUERY_CHUNK = 1 << 21  # points per chunk: launch, reordering and streaming unit; bounded memory for any N
QUERY_PORTABLE = False  # True: kernels/query.cl without its x86 AVX-512 builtins (other devices' path; the tests run it)
QUERY_POINTS_PER_ITEM = 16  # consecutive points per work-item of kernels/query.cl, a multiple of its 16-point blocks (32, 64: no gain seen)
BUCKET_POINTS = 1024  # reordering: buckets are made coarse enough for about this many points each, on average
BUCKET_RANGES = 32  # reordering: ranges of consecutive points counted and scattered in parallel
COHERENT_RUN = 8  # reordering: a chunk whose points come in runs of this many in a bucket on average is left as is
COHERENT_SAMPLE = 512  # reordering: pairs of consecutive points sampled to see whether a chunk comes in runs


@dataclasses.dataclass(frozen=True)
class QueryArgs:
    """The arguments of ``query`` in kernels/query.cl, named, in the kernel's order (``query_scene``
    takes the same, then :class:`shgrid.volume.query_scene.SceneArgs`)."""

    records: object        # buffer: (nprobes, 32) float32 probe records (float16 with half; shgrid.volume.record)
    nearest: object        # buffer: (nprobes,) int32 nearest valid probe
    visibility: object     # buffer: (nprobes, O*O, 2) float32 (one dummy map without the layer)
    vis_size: int          # O
    leak_mode: int         # index in LEAK_MODES
    probe_offsets: object  # buffer: (nprobes, 3) float32 relocation offsets (one dummy without the layer)
    relocated: bool        # the volume has a relocation layer
    positions: object      # buffer: (n, 3) float32
    normals: object        # buffer: (n, 3) float32
    out: object            # buffer: (n, 3) float32
    outside: object        # buffer: 2 int32, points outside the box and points with bad input
    order: object          # buffer: (n,) int32 visiting order (query_order), or a dummy
    use_order: bool
    grid: Grid             # lx ly lz, hx hy hz, nx ny nz
    normal_offset: float
    sigma: tuple           # sigma1, sigma2
    clamp_negative: bool
    n: int

    def values(self) -> list:
        g = self.grid
        return [self.records, self.nearest, self.visibility, np.int32(self.vis_size), np.int32(self.leak_mode),
                self.probe_offsets, np.int32(bool(self.relocated)),
                self.positions, self.normals, self.out, self.outside, self.order, np.int32(bool(self.use_order)),
                *grid_values(g), np.float32(self.normal_offset),
                np.float32(self.sigma[0]), np.float32(self.sigma[1]), np.int32(bool(self.clamp_negative)),
                np.int32(self.n)]


def grid_values(g: Grid) -> list:
    """lx ly lz, hx hy hz (float32), nx ny nz (int32): the grid as the kernels take it."""
    return [*(np.float32(v) for v in g.bounds_min), *(np.float32(v) for v in g.bounds_max),
            *(np.int32(d) for d in g.dims)]


def launch_size(count: int, per_item: int, local) -> tuple[int]:
    """The global size for ``count`` points, ``per_item`` a work-item, in whole work-groups of ``local``."""
    step = local[0] if local else 1
    items = -(-count // per_item)
    return (-(-items // step) * step,)


def query_defines(half: bool = False, wide: bool = False) -> dict:
    """The ``-D`` constants of kernels/query.cl (``half``: float16 probe records; ``wide``: per-probe
    arrays past 32-bit offsets, :func:`wide_offsets`, which only the portable path indexes)."""
    return {**sh.kernel_defines(), **record.kernel_defines(half), "QUERY_POINTS_PER_ITEM": QUERY_POINTS_PER_ITEM,
            "QUERY_PORTABLE": int(QUERY_PORTABLE or wide)}


def wide_offsets(probes: int, vis_floats: int) -> bool:
    """Whether a volume of ``probes`` probes (``vis_floats`` floats of visibility map each) has a
    per-probe array whose float offsets pass 2^31, where kernels/query.cl's AVX-512 gathers (32-bit
    offsets) would wrap: the probe records, the visibility maps or the relocation offsets."""
    per_probe = max(record.kernel_defines()["VOLUME_RECORD"], int(vis_floats), 3)
    return int(probes) * per_probe >= 1 << 31


def bucket_layout(grid: Grid, count: int) -> tuple[int, tuple[int, int, int]]:
    """The reordering's buckets for ``count`` points: cells per bucket edge (a power of 2) and buckets per axis.

    The smallest edge (in cells) that leaves about :data:`BUCKET_POINTS` points or more in a
    bucket on average: a bucket's probes ((edge + 1)³ records) then serve all of its points from
    cache, and the counts stay small.
    """
    cells = [max(d - 1, 1) for d in grid.dims]
    edge = 1
    while edge < max(cells):
        buckets = math.prod(-(-c // edge) for c in cells)
        if buckets * BUCKET_POINTS <= max(count, 1):
            break
        edge *= 2
    return edge, tuple(-(-c // edge) for c in cells)


def check_points(positions: np.ndarray, normals: np.ndarray, first_row: int = 0) -> np.ndarray:
    """Refuse non-finite positions and zero or non-finite normals, naming the first bad row
    (``first_row`` is the row number of the first given, for chunks of a longer input); returns
    the normals, made unit where float32 could not square them."""
    p = positions
    last = first_row + len(p) - 1
    with np.errstate(over="ignore", invalid="ignore"):
        bad = np.zeros(len(p), bool) if np.isfinite(p.sum()) else ~np.isfinite(p).all(axis=1)
    if bad.any():
        row = int(np.argmax(bad))
        raise ShgridError(f"position at row {first_row + row} is not finite ({', '.join(map(repr, p[row].tolist()))}); "
                          f"{int(bad.sum())} bad rows in rows {first_row}..{last}")
    return check_normals(normals, first=first_row, scope=f"in rows {first_row}..{last}")


def query_volume(volume, positions, normals, options: QueryOptions | None = None, *, reference: bool = False,
                 out: np.ndarray | None = None, chunk: int = QUERY_CHUNK, reorder: bool = True,
                 progress: bool = False, **keywords):
    """Irradiance (or radiosity, or exitant radiance) at points: ``ProbeVolume.irradiance`` without its
    ``return_outside``.

    The points are read and answered in chunks of ``chunk``: any array (an ``np.memmap`` too) of
    any length, with temporaries of a chunk's size; the results go into ``out`` as they come.

    Parameters
    ----------
    volume : ProbeVolume
    positions, normals : array_like, shape (N, 3)
    options : QueryOptions, optional
        Or the same as ``keywords`` (not both).
    reference : bool
        The float64 mirror instead of the kernels.
    out : ndarray, shape (N, 3), optional
        Where the results go (e.g. ``np.lib.format.open_memmap``): float32 (float64 with
        ``reference``), writeable.
    chunk : int
        Points per chunk.
    reorder : bool
        Visit each chunk's points bucket by bucket (:func:`query_order`): the same bits, faster
        where neighbouring points are far apart in the input.
    progress : bool
        A progress bar (:func:`shgrid.core.progress.progress`) over the points.

    Returns
    -------
    values : ndarray, shape (N, 3), float32 (float64 with ``reference``): ``out`` where given
    outside : int
        Points outside the box (clamped to it).
    """
    p = positions if isinstance(positions, np.ndarray) else np.asarray(positions)
    if p.ndim != 2 or p.shape[1] != 3 or not np.issubdtype(p.dtype, np.number):
        raise ShgridError(f"positions have shape {p.shape}, expected (N, 3) numbers")
    n = normals if isinstance(normals, np.ndarray) else np.asarray(normals)
    if n.shape[-1:] != (3,) or not np.issubdtype(n.dtype, np.number):
        raise ShgridError(f"normals have shape {n.shape} and dtype {n.dtype}, expected (..., 3) numbers")
    if n.shape != p.shape:
        raise ShgridError(f"normals have shape {n.shape}, positions {p.shape}: give one normal per position")
    check_chunk(chunk)
    count = len(p)
    dtype = np.float64 if reference else np.float32
    if out is None:
        out = np.empty((count, 3), dtype)
    elif not (isinstance(out, np.ndarray) and out.shape == (count, 3) and out.dtype == dtype and out.flags.writeable):
        raise ShgridError(f"out must be a writeable ({count}, 3) {np.dtype(dtype).name} array, got "
                          f"{getattr(out, 'shape', None)} {getattr(out, 'dtype', type(out).__name__)}")
    opts = QueryOptions.from_keywords(options, **keywords)
    factor = opts.albedo_factor(count)
    opts = opts.resolve(volume)
    run = chunk_query(volume, opts, reference, reorder, min(chunk, count))
    bar = progress_bar(total=count, desc="query", unit="point", min_items=0) if progress else None
    outside = 0
    try:
        for start in range(0, count, chunk):
            stop = min(start + chunk, count)
            outside += run(p[start:stop], n[start:stop], out[start:stop], start)
            if factor is not None:
                np.multiply(out[start:stop], factor if factor.ndim == 1 else factor[start:stop], out=out[start:stop])
            if bar is not None:
                bar.update(stop - start)
    finally:
        if bar is not None:
            bar.close()
    return out, outside


def check_chunk(chunk) -> None:
    """Refuse a chunk size that is not a whole number of points >= 1."""
    if not (isinstance(chunk, (int, np.integer)) and chunk >= 1):
        raise ShgridError(f"chunk must be a whole number of points >= 1, got {chunk!r}")


def chunk_query(volume, options: QueryOptions, reference: bool, reorder: bool, chunk: int):
    """What answers one chunk at a time for resolved options: :class:`ReferenceQuery` (the float64
    mirror, which has no exact direct light) or :class:`KernelQuery` sized for ``chunk``."""
    if not reference:
        return KernelQuery(volume, options, reorder, chunk)
    if options.exact_direct:
        raise ShgridError("reference=True does not mirror direct='exact' (Monte-Carlo light sampling)")
    return ReferenceQuery(volume, options)


class ReferenceQuery:
    """The float64 mirror on one chunk at a time (:mod:`shgrid.reference.query`)."""

    def __init__(self, volume, options: QueryOptions):
        self.volume, self.options = volume, options
        coeffs, validity = volume.layer(options.source_layer), volume.validity
        if options.half:  # what the kernel reads: the float32 records rounded to float16
            volume.records(options.source_layer, half=True)  # refuses what float16 cannot hold
            coeffs = np.asarray(coeffs, np.float32).astype(np.float16).astype(np.float64)
            validity = np.asarray(validity, np.float32).astype(np.float16).astype(np.float64)
        self.coeffs, self.validity = coeffs, validity

    def __call__(self, positions, normals, out, first_row: int) -> int:
        o, v = self.options, self.volume
        normals = check_points(positions, normals, first_row)
        args = (self.coeffs, self.validity, v.nearest_valid, v.grid, positions, normals)
        if o.leak == "trace":
            e, outside = reference_query_scene(*args, o.scene, o.normal_offset, o.sigma, o.clamp_negative,
                                               relocation=v.relocation)
        else:
            e, outside = reference_query(*args, o.normal_offset, o.sigma, o.clamp_negative, leak=o.leak,
                                         visibility=v.visibility, relocation=v.relocation)
        out[...] = e
        return outside


class Scratch:
    """The reordering's arrays for chunks of up to ``chunk`` points in ``buckets`` buckets, and their
    buffers: counts (BUCKET_RANGES, buckets), keys, order (chunk,) int32, the results in visiting
    order (chunk, 3) and the points in visiting order (chunk, 8) float32."""

    def __init__(self, chunk: int, buckets: int):
        self.key = (chunk, buckets)
        self.arrays = (np.empty((BUCKET_RANGES, buckets), np.int32), np.empty(chunk, np.int32),
                       np.empty(chunk, np.int32), np.empty((chunk, 3), np.float32), cl.aligned_empty((chunk, 8)))
        self.bufs = [cl.to_device(a, write=True) for a in self.arrays]


_IDLE_SCRATCH: list = []  # at most one Scratch no KernelQuery holds, for the next of the same size
_SCRATCH_LOCK = threading.Lock()


def take_scratch(chunk: int, buckets: int) -> Scratch:
    """A :class:`Scratch` of that size for one KernelQuery alone: the idle one where it fits (a new
    one's memory is first touched in the call, about 20 ms a million points here), else a new one."""
    with _SCRATCH_LOCK:
        if _IDLE_SCRATCH and _IDLE_SCRATCH[0].key == (chunk, buckets):
            return _IDLE_SCRATCH.pop()
    return Scratch(chunk, buckets)


def give_back_scratch(scratch: Scratch) -> None:
    """Keep ``scratch`` (no longer used) as the idle one, in place of any other."""
    with _SCRATCH_LOCK:
        _IDLE_SCRATCH[:] = [scratch]


def release_scratch() -> int:
    """Free the idle reordering arrays that queries keep for the next call (a long-lived process
    that is done querying); returns the bytes let go. Queries still running keep their own."""
    with _SCRATCH_LOCK:
        freed = sum(a.nbytes for s in _IDLE_SCRATCH for a in s.arrays)
        _IDLE_SCRATCH.clear()
    return freed


class KernelQuery:
    """The kernels on one chunk at a time, for resolved options (:meth:`QueryOptions.resolve`): the
    volume's buffers made and the kernels built once, the reordering's arrays sized for ``chunk``."""

    def __init__(self, volume, options: QueryOptions, reorder: bool = True, chunk: int = QUERY_CHUNK):
        self.queue = cl.get_queue()
        self.use_scene = query_scene.traces_scene(options)
        vis = volume.visibility if volume.visibility is not None else np.zeros((1, 1, 1, 1, 2), np.float32)
        if self.use_scene:
            self.kern, self.scene_args = query_scene.scene_kernel(options)
        else:
            wide = wide_offsets(volume.grid.count, vis.shape[-2] * vis.shape[-1])
            self.kern = cl.kernel("query.cl", "query", query_defines(options.half, wide))
            self.scene_args = []
        self.outside = np.zeros(2, np.int32)  # points outside the box, points with bad input
        self.outside_buf = cl.to_device(self.outside, write=True)
        self.grid = volume.grid
        self.reorder = bool(reorder) and chunk > 1
        if self.reorder:
            self.edge, self.bucket_dims = bucket_layout(volume.grid, chunk)
            buckets = math.prod(self.bucket_dims)
            scratch = take_scratch(chunk, buckets)
            weakref.finalize(self, give_back_scratch, scratch)
            self.counts, self.keys, self.order, self.sorted, self.points = scratch.arrays
            self.bufs = scratch.bufs
            self.order_kernels = [cl.kernel("query.cl", name, query_defines())
                                  for name in ("query_buckets", "query_offsets", "query_scatter", "query_gather")]
        dummy = cl.to_device(np.zeros(1, np.int32))
        offsets = (np.zeros(3, np.float32) if volume.relocation is None
                   else np.ascontiguousarray(volume.relocation, np.float32))
        self.base = QueryArgs(records=cl.to_device(volume.records(options.source_layer, options.half)),
                              nearest=cl.to_device(volume.nearest_valid), visibility=cl.to_device(vis),
                              vis_size=math.isqrt(vis.shape[-2]), leak_mode=LEAK_MODES.index(options.leak),
                              probe_offsets=cl.to_device(offsets), relocated=volume.relocation is not None,
                              positions=None, normals=None, out=None, outside=self.outside_buf,
                              order=self.bufs[2] if self.reorder else dummy, use_order=False, grid=volume.grid,
                              normal_offset=options.normal_offset, sigma=options.sigma,
                              clamp_negative=options.clamp_negative, n=0)

    def __call__(self, positions, normals, out, first_row: int = 0) -> int:
        """Irradiance at a chunk's points into ``out`` (float32); returns the points outside the box.
        Bad input is named (its rows counted from ``first_row``)."""
        e, outside, bad = self.run(positions, normals, out)
        if bad:
            # The kernel saw a bad row: name it, or (finite normals beyond float32's squares)
            # hand the kernel unit normals and run again.
            e, outside, _ = self.run(positions, check_points(positions, normals, first_row), out)
        return outside

    def run(self, positions, normals, out):
        """(E (m, 3) float32 in ``out``, points outside the box, points with a bad position or normal)
        for unchecked input."""
        m = positions.shape[0]
        if m == 0:
            return out, 0, 0
        self.outside[:] = 0
        pos = np.ascontiguousarray(positions, dtype=np.float32)  # zero-copy where already float32, contiguous
        nor = np.ascontiguousarray(normals, dtype=np.float32)
        direct = out.flags.c_contiguous and out.dtype == np.float32
        dst_host = out if direct else np.empty((m, 3), np.float32)
        dst = cl.to_device(dst_host, write=True)
        pbuf, nbuf = cl.to_device(pos), cl.to_device(nor)
        use_order = self.reorder and m > 1 and not self.in_runs(pos)
        if use_order:  # the kernel reads the points in visiting order and writes the results in that order
            self.visit_order(pbuf, nbuf, m, with_order=self.use_scene)
            if not self.use_scene:  # query.cl reads the sorted records, query_scene.cl through order
                pbuf = nbuf = self.bufs[4]
        args = dataclasses.replace(self.base, positions=pbuf, normals=nbuf, out=self.bufs[3] if use_order else dst,
                                   use_order=use_order, n=m)
        self.kern.set_args(*args.values(), *self.scene_args)
        local = (64,) if cl.is_cpu() and not self.use_scene else ((1,) if cl.is_cpu() else None)
        per_item = 1 if self.use_scene else QUERY_POINTS_PER_ITEM  # query.cl: points per work-item
        cl.run(self.kern, self.queue, launch_size(m, per_item, local), local)
        if use_order:  # each result back at its point's index
            gather = self.order_kernels[3]
            gather.set_args(self.bufs[1], self.bufs[3], dst, np.int32(m))
            local = (64,) if cl.is_cpu() else None
            cl.run(gather, self.queue, launch_size(m, QUERY_POINTS_PER_ITEM, local), local)
        cl.read_back(self.queue, dst, dst_host)
        cl.read_back(self.queue, self.outside_buf, self.outside)
        if not direct:
            out[...] = dst_host
        return out, int(self.outside[0]), int(self.outside[1])

    def in_runs(self, positions: np.ndarray) -> bool:
        """Whether a chunk's points already come in runs of :data:`COHERENT_RUN` or more points per
        bucket on average (a mesh's vertices, a renderer's tiles), judged on :data:`COHERENT_SAMPLE`
        pairs of consecutive points: sorting them would not pay."""
        m = len(positions)
        first = np.unique(np.linspace(0, m - 2, min(COHERENT_SAMPLE, m - 1)).astype(np.int64))
        pairs = positions[np.concatenate([first, first + 1])]
        keys = bucket_keys(self.grid, pairs, self.edge, self.bucket_dims)
        changes = int(np.count_nonzero(keys[:len(first)] != keys[len(first):]))
        return changes * COHERENT_RUN <= len(first)

    def visit_order(self, positions_buf, normals_buf, m: int, with_order: bool = True) -> None:
        """Enqueue the counting sort of kernels/query.cl for m points: ``self.points`` gets their
        records in visiting order (what query.cl reads), ``self.keys`` each point's slot (what
        query_gather reads) and, ``with_order``, ``self.order`` the point of each slot (what
        query_scene.cl reads)."""
        counts, keys, order, _, points = self.bufs
        buckets_k, offsets_k, scatter_k, _ = self.order_kernels
        nb = math.prod(self.bucket_dims)
        ranges = BUCKET_RANGES
        span = -(-m // ranges)
        buckets_k.set_args(positions_buf, *grid_values(self.grid), np.int32(self.edge.bit_length() - 1),
                           *(np.int32(b) for b in self.bucket_dims), np.int32(m), np.int32(span), keys, counts)
        cl.run(buckets_k, self.queue, (ranges,), (1,))
        offsets_k.set_args(counts, np.int32(nb), np.int32(ranges))
        cl.run(offsets_k, self.queue, (1,), (1,))
        scatter_k.set_args(keys, counts, np.int32(nb), np.int32(m), np.int32(span), positions_buf, normals_buf,
                           points, order, np.int32(bool(with_order)))
        cl.run(scatter_k, self.queue, (ranges,), (1,))


def query_order(volume, positions, chunk: int | None = None) -> np.ndarray:
    """The order in which the kernel visits ``positions`` (one chunk's): kernels/query.cl's
    counting sort, read back (mirror: :func:`shgrid.reference.query.visiting_order`)."""
    p = np.ascontiguousarray(positions, dtype=np.float32).reshape(-1, 3)
    m = len(p)
    k = KernelQuery(volume, QueryOptions(leak="none").resolve(volume), True, chunk or max(m, 1))
    if m < 2:
        return np.arange(m, dtype=np.int32)
    buf = cl.to_device(p)
    k.visit_order(buf, buf, m)
    cl.read_back(k.queue, k.bufs[2], k.order)
    return k.order[:m].copy()
