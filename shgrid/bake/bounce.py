"""One bounce of a brick of probes (``kernels/bounce.cl``): light reflected twice more.

Geometry does not change, so a bounce re-uses the capture's final-gather hits: at every gather hit
y the previous bounce's *indirect* volume (light reflected by surfaces only) gives the irradiance,
albedo_x albedo_y / π of it reaches the probe, and the texel maps are projected again. Direct light
is never taken from the volume, and the first two reflections are traced exactly in the capture,
so nothing is counted twice and the volume's interpolation error is attenuated twice.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core import cl
from ..projection.project import project_weighted
from .capture import project_halves
from .context import KernelGrid, bake_context
from ..scene.bake_settings import BakeSettings


def capture_reflections(target: int) -> int:
    """Reflections the capture gives of a bake of ``target`` reflections: 1 and 2 (the second through
    the final-gather rays), or 1 alone for an odd count, since each bounce pass adds two."""
    return 1 if target % 2 else 2


def bounce_passes(target: int) -> int:
    """Bounce passes a bake of ``target`` reflections runs at most (after :func:`capture_reflections`)."""
    return max(0, -(-(target - capture_reflections(target)) // 2))


@dataclass(frozen=True)
class BounceLaunch:
    """The arguments of ``bounce`` in kernels/bounce.cl, by name, in the kernel's order.

    Device buffers are ``cl.to_device`` buffers (B probes of the brick).
    """

    # __kernel void bounce(
    records: object         # __global const float *records       previous indirect volume (volume_sample.h)
    nearest: object         # __global const int *nearest         its nearest valid probes
    grid: KernelGrid        # lx, ly, lz, hx, hy, hz, gnx, gny, gnz, normal_offset
    n_probes: int           # const int n_probes
    ray_gcode: object       # __global const int *ray_gcode       (B, 6 S² K²) from capture.cl
    ray_mask: object        # __global const uchar *ray_mask
    ray_gather: object      # __global const float *ray_gather    (B, 6 S² K², 9)
    out: object             # __global float *out                 (B, 6 S², 3)

    def set_args(self, kernel) -> None:
        """``kernel.set_args`` with every argument in the order and type of the signature above."""
        kernel.set_args(self.records, self.nearest, *self.grid.kernel_args(), np.int32(self.n_probes),
                        self.ray_gcode, self.ray_mask, self.ray_gather, self.out)

    def run(self, kernel, queue, items: int) -> None:
        """Set the arguments and run ``items`` work-items to completion: the buffers this launch
        holds (some made only for it) stay alive until the kernel is done with them."""
        self.set_args(kernel)
        cl.run(kernel, queue, (items,), (1,) if cl.is_cpu() else None).wait()

def bounce_brick(scene, s: BakeSettings, b0: int, b1: int, rays, records, nearest, wanted=frozenset()):
    """Two more reflections for probes [b0, b1) (reflections m + 1, m + 2 from the gather hits).

    Parameters
    ----------
    scene : shgrid.scene.Scene
    s : BakeSettings
    b0, b1 : int
        Flat grid indices of the brick.
    rays : ndarray, shape (n 6 S² K²,), RAY_DTYPE (``capture.py``)
        The brick's hit records (their final-gather fields).
    records, nearest : ndarray
        The previous bounce's indirect volume in its kernel layout (``probe_records``) and its
        nearest valid probes (light reflected by surfaces only).
    wanted : set of int
        Probes whose texel maps to return (saved cube maps).

    Returns
    -------
    coeffs : ndarray, shape (n, 3, 9, 3), float64
        The projection of albedo_x albedo_y / π · E_ind(gather hit), then of its two halves
        (``capture.project_halves``).
    maps : dict
        {probe: (6 S², 3) float32} for the wanted probes of the brick.
    """
    ctx = bake_context(scene, s)
    kern = cl.kernel("bounce.cl", "bounce", ctx.defines)
    queue = cl.get_queue()
    n = b1 - b0
    tex = np.empty((n, ctx.texels, 3), np.float32)
    rays = np.asarray(rays)
    records = cl.aligned(np.asarray(records, np.float32))  # aligned vector loads (volume_sample.h)
    out = cl.to_device(tex, write=True)
    BounceLaunch(
        records=cl.to_device(records), nearest=cl.to_device(np.ascontiguousarray(nearest)), grid=ctx.kernel_grid,
        n_probes=n, ray_gcode=cl.to_device(np.ascontiguousarray(rays["gcode"])),
        ray_mask=cl.to_device(np.ascontiguousarray(rays["mask"])),
        ray_gather=cl.to_device(np.ascontiguousarray(rays["gather"], np.float32)), out=out,
    ).run(kern, queue, ctx.items(n))
    cl.read_back(queue, out, tex)
    maps = {p: tex[p - b0].copy() for p in sorted(wanted) if b0 <= p < b1}
    full = project_weighted(tex, ctx.weights).astype(np.float64)[:, None]
    return np.concatenate([full, project_halves(tex, ctx.weights, s.face_size)], axis=1), maps
