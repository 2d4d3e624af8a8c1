"""Queries that trace the scene: the host side of ``kernels/query_scene.cl``.

Leak "trace" (the segments from a point to its 8 probes tested against the level) and exact direct
light (shadow rays at the point itself) run this kernel. It takes the arguments of
``kernels/query.cl`` (:class:`shgrid.volume.query.QueryArgs`), then :class:`SceneArgs`;
:class:`shgrid.volume.query.KernelQuery` launches it in the same chunks. Float64 mirror of its leak
"trace": :mod:`shgrid.reference.query_scene` (exact direct light, Monte-Carlo, has none).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..core import cl
from . import record


@dataclasses.dataclass(frozen=True)
class SceneArgs:
    """The trailing arguments of ``query_scene`` in kernels/query_scene.cl: the level and the light samples."""

    lighting: object       # shgrid.trace.lighting.SceneLighting
    direct_exact: bool
    seed: int

    def values(self) -> list:
        lit = self.lighting
        return [*lit.bvh_args(), *lit.lighting_args(), np.float32(lit.tracer.epsilon),
                np.int32(bool(self.direct_exact)), np.uint32(self.seed)]


def traces_scene(options) -> bool:
    """Whether resolved :class:`~shgrid.volume.options.QueryOptions` need this kernel (a scene, and
    leak "trace" or exact direct light)."""
    return options.scene is not None and (options.leak == "trace" or options.exact_direct)


def scene_kernel(options):
    """The ``query_scene`` kernel for resolved options that trace the scene, and its trailing
    argument values (:class:`SceneArgs`)."""
    from ..trace.lighting import scene_lighting   # the lighting stack loads only when a query traces

    lighting = scene_lighting(options.scene)
    kern = cl.kernel("query_scene.cl", "query_scene",
                     {**lighting.defines(int(options.direct_samples), whole=True), **record.kernel_defines(options.half)})
    return kern, SceneArgs(lighting, options.exact_direct, int(options.seed)).values()
