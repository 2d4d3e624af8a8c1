"""Probe relocation: probes inside geometry or too close to a surface are moved within their cell.

What Unity's adaptive probe volumes call *virtual offset* and DDGI *probe relocation*. Before the
capture, every probe of the grid sends :data:`TEST_RAYS` rays (a Fibonacci sphere, the same for
every probe) through the scene's tracer. A probe needs moving when

- more than :data:`BACKFACE_LIMIT` of them hit a back face (it stands inside a closed object or
  behind a one-sided wall: the bake would call it invalid), or
- its nearest front hit is closer than :data:`CLEARANCE` × the smallest probe spacing (it stands
  practically on a surface).

Such a probe is tried at the candidate positions of a lattice inside its cell,
:data:`CANDIDATES` per axis from −:data:`MAX_SHIFT` to +:data:`MAX_SHIFT` × the spacing (so a
moved probe stays nearer its own grid point than any other), and goes to the candidate that sees
the fewest back faces, then the most clearance (capped at the wanted clearance: no farther than
needed), then the nearest to its grid point, then the first in lattice order. A probe that no
candidate improves stays where it is. Every step is a function of the scene and the grid: the
offsets are the same whatever the brick size, the runner or a resumed bake.

A back face is one the capture counts (a double-sided material's back side is a front side). The
probe's validity is then measured by the capture at the moved position; queries keep the grid's
trilinear weights (as APV does) and the leak modes use the moved positions (``relocation`` layer,
CONVENTIONS §6).
"""

from __future__ import annotations

import numpy as np

from ..volume.info import fibonacci_directions

TEST_RAYS = 96          # rays per probe and candidate position
BACKFACE_LIMIT = 0.0    # a probe seeing a larger fraction of back faces is moved
# ... and one whose nearest front hit is closer than this × the smallest spacing: practically on the
# surface. Moving valid probes that stand farther off scored worse against Mitsuba in the Cornell
# box (clearance 0.02, 0.1, 0.25 of the spacing: median 7.38, 7.41, 7.41 % where 0 gives 7.31 %;
# validation/README.md), since queries keep the grid point's weight.
CLEARANCE = 0.01
MAX_SHIFT = 0.45        # candidates lie within ± this × the spacing of the grid point, per axis
# Candidate positions per axis, odd (the grid point is the middle one): 125 candidates of 96 rays
# per moved probe. 7 per axis (343, 2.7 times the rays) scored the same on the Cornell box
# (median 7.31 % / p90 31.5 % against 7.30 / 31.3).
CANDIDATES = 5
BATCH_POINTS = 8192     # points (probes or candidates) traced in one go: 786k rays, bounded memory


def _single_sided_back(scene, hits) -> np.ndarray:
    """(N,) bool: rays that hit a back face the capture counts (not a double-sided material's)."""
    back = hits.hit & ~hits.front
    if back.any() and any(m.double_sided for m in scene.materials):
        double = np.array([m.double_sided for m in scene.materials], bool)
        tri = np.where(back, hits.triangle, 0)
        back &= ~double[np.asarray(scene.tri_material)[tri]]
    return back


def probe_tests(scene, tracer, positions, directions=None):
    """Back-face fraction and clearance of points: what relocation looks at.

    Parameters
    ----------
    scene : shgrid.scene.Scene
    tracer : shgrid.trace.tracer.Tracer
    positions : ndarray, shape (N, 3)
    directions : ndarray, shape (R, 3), optional
        Default :data:`TEST_RAYS` Fibonacci directions.

    Returns
    -------
    backface : ndarray, shape (N,), float64
        Fraction of the rays that hit a back face.
    clearance : ndarray, shape (N,), float64
        Distance to the nearest front hit (``inf`` when no ray hits a front face).
    """
    d = fibonacci_directions(TEST_RAYS) if directions is None else np.asarray(directions, np.float64)
    p = np.asarray(positions, np.float64).reshape(-1, 3)
    backface, clearance = np.zeros(len(p)), np.full(len(p), np.inf)
    if not int(scene.triangle_count):
        return backface, clearance
    for s in range(0, len(p), BATCH_POINTS):
        q = p[s:s + BATCH_POINTS]
        hits = tracer.closest(np.repeat(q, len(d), axis=0), np.tile(d, (len(q), 1)))
        back_ray = _single_sided_back(scene, hits)
        front = (hits.hit & ~back_ray).reshape(len(q), len(d))
        t = np.where(front, hits.t.reshape(len(q), len(d)).astype(np.float64), np.inf)
        backface[s:s + len(q)] = back_ray.reshape(len(q), len(d)).mean(axis=1)
        clearance[s:s + len(q)] = t.min(axis=1)
    return backface, clearance


def candidate_offsets(spacing) -> np.ndarray:
    """(C, 3) offsets of the candidate lattice in metres, in lattice order (x fastest, z slowest);
    flat axes (spacing 0) are not moved along."""
    half = CANDIDATES // 2
    steps = MAX_SHIFT * np.arange(-half, half + 1) / half     # the grid point itself exactly 0
    axes = [steps * s if s > 0 else np.zeros(1) for s in np.asarray(spacing, np.float64)]
    z, y, x = np.meshgrid(axes[2], axes[1], axes[0], indexing="ij")
    return np.stack([x.reshape(-1), y.reshape(-1), z.reshape(-1)], axis=-1)


def wanted_clearance(grid) -> float:
    """The clearance (metres) a probe should have: :data:`CLEARANCE` × the smallest spacing (0 for one probe)."""
    s = np.asarray(grid.spacing, np.float64)
    return float(CLEARANCE * s[s > 0].min()) if (s > 0).any() else 0.0


def relocate_probes(scene, tracer, grid, positions=None):
    """Offsets that move the grid's probes out of geometry and away from surfaces.

    Parameters
    ----------
    scene : shgrid.scene.Scene
    tracer : shgrid.trace.tracer.Tracer
    grid : shgrid.core.grid.Grid
    positions : ndarray, shape (N, 3), optional
        The grid's probe positions in flat order (default ``grid.positions()``).

    Returns
    -------
    ndarray, shape (N, 3), float64
        Per probe, the offset from its grid position in metres (zero for probes that stay);
        every component within ``MAX_SHIFT`` × the spacing of its axis; float32 values (what the
        volume's ``relocation`` layer stores).
    """
    p = grid.positions().reshape(-1, 3) if positions is None else np.asarray(positions, np.float64)
    offsets = np.zeros_like(p)
    if len(p) == 0 or not int(scene.triangle_count):
        return offsets
    want = wanted_clearance(grid)
    d = fibonacci_directions(TEST_RAYS)
    back, clear = probe_tests(scene, tracer, p, d)
    move = np.flatnonzero((back > BACKFACE_LIMIT) | (clear < want))
    if len(move) == 0:
        return offsets
    cand = candidate_offsets(grid.spacing)
    dist = np.linalg.norm(cand, axis=1)
    per_batch = max(1, BATCH_POINTS // len(cand))
    for s in range(0, len(move), per_batch):
        idx = move[s:s + per_batch]
        pts = (p[idx, None, :] + cand[None, :, :]).reshape(-1, 3)
        b, c = probe_tests(scene, tracer, pts, d)
        b = b.reshape(len(idx), -1)
        c = np.minimum(c.reshape(len(idx), -1), want)
        # Fewest back faces, then most clearance (up to the wanted), then nearest, then lattice order.
        keys = (np.broadcast_to(dist, b.shape), -c, b)
        order = np.lexsort(keys, axis=-1)[:, 0]
        rows = np.arange(len(idx))
        best_b, best_c = b[rows, order], c[rows, order]
        here_b, here_c = back[idx], np.minimum(clear[idx], want)
        better = (best_b < here_b) | ((best_b == here_b) & (best_c > here_c))
        offsets[idx[better]] = cand[order[better]]
    return offsets.astype(np.float32).astype(np.float64)  # what the volume's layer stores
