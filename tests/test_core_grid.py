"""Grid.locate (shgrid/core/grid.py): the cell around a point, as kernels/volume_sample.h finds it."""

import numpy as np
import pytest

from shgrid.core.grid import CORNERS, Grid

# Trilinear reproduction of a linear function on O(1) coordinates, float64.
ATOL_LOCATE = 1e-12

GRIDS = [((-1, 0, 2), (1, 2.5, 3), (5, 4, 3)), ((0, 0, 0), (2, 0, 1), (3, 1, 2)), ((0, 1, 0), (0, 1, 0), (1, 1, 1)),
         ((-2, -2, -2), (2, 2, 2), (2, 2, 2))]


def clamped(grid, p):
    """The point a query samples: clamped to the box, and on one-probe axes at the box's centre."""
    lo, hi = np.array(grid.bounds_min), np.array(grid.bounds_max)
    q = np.clip(p, lo, hi)
    return np.where(np.array(grid.dims) == 1, (lo + hi) / 2, q)


@pytest.mark.parametrize("box", GRIDS, ids=lambda b: "x".join(map(str, b[2])))
def test_trilinear_weights_reproduce_linear_functions(box, rng):
    grid = Grid(*box)
    p = rng.uniform(np.array(grid.bounds_min) - 0.5, np.array(grid.bounds_max) + 0.5, (500, 3))
    cell = grid.locate(p)
    pos = grid.positions().reshape(-1, 3)
    w = np.stack([cell.weights(c) for c in range(8)], axis=1)
    assert ((cell.fractions >= 0) & (cell.fractions <= 1)).all()
    np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=ATOL_LOCATE)
    # Σ w_c · x_c is the sampled point itself (trilinear interpolation is exact for linear functions).
    np.testing.assert_allclose(np.einsum("nc,ncd->nd", w, pos[cell.corners]), clamped(grid, p), atol=ATOL_LOCATE)
    lo, hi = np.array(grid.bounds_min), np.array(grid.bounds_max)
    np.testing.assert_array_equal(cell.outside, ((p < lo) | (p > hi)).any(axis=1))


@pytest.mark.parametrize("box", GRIDS, ids=lambda b: "x".join(map(str, b[2])))
def test_nearest_is_the_nearest_probe_in_metres(box, rng):
    grid = Grid(*box)
    p = rng.uniform(np.array(grid.bounds_min) - 0.5, np.array(grid.bounds_max) + 0.5, (500, 3))
    pos = grid.positions().reshape(-1, 3)
    brute = np.argmin(np.linalg.norm(clamped(grid, p)[:, None] - pos[None], axis=-1), axis=1)
    np.testing.assert_array_equal(grid.locate(p).nearest, brute)


def test_corner_order():
    grid = Grid((0, 0, 0), (4, 3, 2), (5, 4, 3))  # spacing 1 m on every axis
    cell = grid.locate([[1.25, 2.5, 0.75]])
    pos = grid.positions().reshape(-1, 3)
    for c in range(8):
        np.testing.assert_array_equal(pos[cell.corners[0, c]], np.array([1, 2, 0]) + CORNERS[c], err_msg=f"corner {c}")
    np.testing.assert_allclose(cell.fractions[0], [0.25, 0.5, 0.75])
    # On the box's upper face the last cell is [n - 2, n - 1], at fraction 1.
    top = grid.locate([[4, 3, 2]])
    assert top.corners[0, 0] == grid.flat_index(3, 2, 1) and (top.fractions == 1).all() and not top.outside[0]


@pytest.mark.parametrize("spacing", [7e-200, 1e-9])
def test_a_tiny_spacing_is_refused_in_one_line(spacing):
    # Found by the scene-grammar fuzz: 7e-200 m made counts of 200 digits, and the GiB estimate overflowed.
    from shgrid.core.errors import ShgridError

    with pytest.raises(ShgridError, match=r"^grid spacing .* m makes more than 67,108,864 probes along x \(1 m\); "
                                          r"use a larger spacing$"):
        Grid.from_spacing((0, 0, 0), (1, 1, 1), spacing)


def test_a_huge_count_names_its_size():
    from shgrid.core.errors import ShgridError

    with pytest.raises(ShgridError, match=r"make 1,000,000,000,000,000,000,000,000,000,000 probes \(about [\d,]+ GiB"):
        Grid((0, 0, 0), (1, 1, 1), (10**10, 10**10, 10**10))
