"""What a volume query computes and how: :class:`QueryOptions`, validated here and nowhere else.

``ProbeVolume.irradiance``, ``shade_mesh`` and the CLI's ``query``/``shade`` build one
:class:`QueryOptions`; its checks that need no volume run when it is made, the rest (the layers a
volume has, per-point albedo) in :meth:`QueryOptions.resolve` and :meth:`QueryOptions.albedo_factor`.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..core.errors import ShgridError
from .arrays import INDIRECT, LAYERS, TOTAL

QUANTITIES = ("irradiance", "radiosity", "radiance")
LEAK_MODES = ("none", "validity", "visibility", "trace")  # index = LEAK_* in kernels/leak.h
DIRECT_MODES = ("volume", "exact")
DIRECT_SAMPLES = 64  # emitter and sky samples per point for exact direct light
WINDOWS = ("none", "hann", "lanczos")
WINDOW_WIDTH = 3.0  # w of the windows below: the first band they would zero (order + 1)
# Default normal offset, as a fraction of the smallest probe spacing: lifts the sample point off
# the surface so that probes just behind it weigh less (the usual "normal bias").
NORMAL_OFFSET_FRACTION = 0.1


def window_factors(window: str = "none", width: float = WINDOW_WIDTH) -> tuple[float, float]:
    """Factors σ_1, σ_2 applied to bands l = 1, 2 against ringing (Sloan, "Stupid SH Tricks").

    ``none``: 1, 1 (the paper's result). ``hann``: σ_l = (1 + cos(π l / w)) / 2.
    ``lanczos``: σ_l = sinc(l / w) = sin(π l / w) / (π l / w). w = ``width`` (default 3, so with
    order 2: hann 0.75, 0.25; lanczos 0.827, 0.413).
    """
    if window not in WINDOWS:
        raise ShgridError(f"unknown window {window!r}: use one of {', '.join(WINDOWS)}")
    if not (width > 0 and np.isfinite(width)):
        raise ShgridError(f"window width must be a positive number, got {width!r}")
    ls = np.array([1.0, 2.0])
    if window == "hann":
        f = np.where(ls < width, 0.5 * (1.0 + np.cos(np.pi * ls / width)), 0.0)
    elif window == "lanczos":
        f = np.sinc(ls / width)
    else:
        f = np.ones(2)
    return float(f[0]), float(f[1])


def default_normal_offset(grid) -> float:
    """``NORMAL_OFFSET_FRACTION`` × the smallest probe spacing of ``grid``, in metres (0 for one probe)."""
    s = grid.spacing
    s = s[s > 0]
    return float(NORMAL_OFFSET_FRACTION * s.min()) if s.size else 0.0


@dataclasses.dataclass(frozen=True, eq=False)
class QueryOptions:
    """The options of an irradiance query (``ProbeVolume.irradiance`` documents each).

    Parameters
    ----------
    quantity : {"irradiance", "radiosity", "radiance"}
        E; B = ρ·E; or Lo = ρ·E/π (CONVENTIONS §1).
    albedo : array_like, shape (3,) or (N, 3), optional
        ρ, required for radiosity and radiance.
    window : {"none", "hann", "lanczos"}; window_width : float
        Ringing control on bands l = 1, 2 (:func:`window_factors`).
    clamp_negative : bool
        Clamp negative irradiance to 0.
    normal_offset : float, optional
        Metres along the normal; default :func:`default_normal_offset` of the volume's grid.
    layer : {"total", "indirect"}
    leak : {"none", "validity", "visibility", "trace"}, optional
        Default: the best the data allows (:meth:`resolve`).
    scene : shgrid.scene.Scene, optional
        For ``leak="trace"`` and ``direct="exact"``.
    direct : {"volume", "exact"}; direct_samples : int; seed : int
        Exact direct light at the point, its samples per point and their seed.
    half : bool
        Probe records stored as half floats on the device: half the memory traffic, each value
        rounded to float16 (relative error at most 2**-11; docs/queries.md bounds the result's).

    Examples
    --------
    >>> [round(s, 6) for s in QueryOptions(window="hann").sigma]
    [0.75, 0.25]
    >>> QueryOptions(quantity="radiance")
    Traceback (most recent call last):
    shgrid.core.errors.ShgridError: radiance needs an albedo (ρ), e.g. albedo=(0.8, 0.8, 0.8)
    """

    quantity: str = "irradiance"
    albedo: object = None
    window: str = "none"
    window_width: float = WINDOW_WIDTH
    clamp_negative: bool = False
    normal_offset: float | None = None
    layer: str = TOTAL
    leak: str | None = None
    scene: object = dataclasses.field(default=None, repr=False)
    direct: str = "volume"
    direct_samples: int = DIRECT_SAMPLES
    seed: int = 0
    half: bool = False

    def __post_init__(self):
        if self.quantity not in QUANTITIES:
            raise ShgridError(f"unknown quantity {self.quantity!r}: use one of {', '.join(QUANTITIES)}")
        if self.quantity != "irradiance":
            object.__setattr__(self, "albedo", _check_albedo(self.quantity, self.albedo))
        window_factors(self.window, self.window_width)
        if self.normal_offset is not None:
            try:
                offset = float(self.normal_offset)
            except (TypeError, ValueError):
                offset = float("nan")
            if not np.isfinite(offset):
                raise ShgridError(f"normal offset must be finite, got {self.normal_offset!r}")
            object.__setattr__(self, "normal_offset", offset)
        if self.leak is not None and self.leak not in LEAK_MODES:
            raise ShgridError(f"unknown leak mode {self.leak!r}: use one of {', '.join(LEAK_MODES)}")
        if self.leak == "trace" and self.scene is None:
            raise ShgridError("leak mode 'trace' needs the scene (--scene SCENE): it traces the point-to-probe segments")
        if self.direct not in DIRECT_MODES:
            raise ShgridError(f"unknown direct mode {self.direct!r}: use one of {', '.join(DIRECT_MODES)}")
        if self.direct == "exact":
            if self.scene is None:
                raise ShgridError("direct light 'exact' needs the scene (--scene SCENE): it traces shadow rays")
            if self.layer != TOTAL:
                raise ShgridError("direct light 'exact' uses the indirect layer itself; leave the layer at total")
            if not (isinstance(self.direct_samples, (int, np.integer)) and self.direct_samples >= 1):
                raise ShgridError(f"direct samples must be a whole number >= 1, got {self.direct_samples!r}")
        if self.layer not in LAYERS:
            raise ShgridError(f"unknown layer {self.layer!r}: use total or indirect")
        if not isinstance(self.half, (bool, np.bool_)):
            raise ShgridError(f"half must be True or False, got {self.half!r}")

    @classmethod
    def from_keywords(cls, options: QueryOptions | None = None, **keywords) -> QueryOptions:
        """``options`` itself, or the options the keywords name; refuses both at once."""
        if options is None:
            return cls(**keywords)
        if not isinstance(options, cls):
            raise ShgridError(f"options must be a QueryOptions, got {type(options).__name__}")
        defaults = {f.name: f.default for f in dataclasses.fields(cls)}
        given = sorted(k for k, v in keywords.items() if not _is_default(v, defaults[k]))
        if given:
            raise ShgridError(f"give the query options either as options=QueryOptions(...) or as keywords, "
                              f"not both (got options and {', '.join(given)})")
        return options

    def keywords(self, *names: str) -> dict:
        """The options as keywords of ``ProbeVolume.irradiance``: those named, or all."""
        return {name: getattr(self, name) for name in names or (f.name for f in dataclasses.fields(self))}

    @property
    def sigma(self) -> tuple[float, float]:
        """The window's factors σ_1, σ_2 (:func:`window_factors`)."""
        return window_factors(self.window, self.window_width)

    @property
    def exact_direct(self) -> bool:
        return self.direct == "exact"

    @property
    def source_layer(self) -> str:
        """The coefficient layer the query reads: ``layer``, or ``indirect`` under exact direct light."""
        return INDIRECT if self.exact_direct else self.layer

    def resolve(self, volume) -> QueryOptions:
        """These options made concrete for ``volume``: the leak mode chosen, the normal offset set.

        The default leak mode is the best the data allows: ``trace`` with a scene, ``visibility``
        when the volume has that layer, else ``validity``. Refuses what the volume cannot answer
        (a missing visibility or indirect layer).
        """
        leak = self.leak
        if leak is None:
            leak = "trace" if self.scene is not None else ("visibility" if volume.visibility is not None else "validity")
        if leak == "visibility" and volume.visibility is None:
            raise ShgridError("leak mode 'visibility' needs the volume's visibility layer; bake it with "
                              "shgrid bake, or use --leak validity or --leak trace --scene SCENE")
        if self.exact_direct and volume.indirect is None:
            raise ShgridError("direct light 'exact' needs the volume's indirect. layer; bake it with shgrid bake")
        offset = default_normal_offset(volume.grid) if self.normal_offset is None else self.normal_offset
        return dataclasses.replace(self, leak=leak, normal_offset=offset)

    def albedo_factor(self, count: int):
        """What irradiance is multiplied by for the quantity at ``count`` points: ``None`` (irradiance),
        ρ (radiosity) or ρ/π (radiance), shape (3,) or (count, 3), float64."""
        if self.quantity == "irradiance":
            return None
        rho = self.albedo
        if rho.shape not in ((3,), (count, 3)):
            raise ShgridError(f"albedo must be 3 non-negative numbers or one per point, got shape {rho.shape}")
        return rho if self.quantity == "radiosity" else rho / np.pi


def _check_albedo(quantity: str, albedo) -> np.ndarray:
    if albedo is None:
        raise ShgridError(f"{quantity} needs an albedo (ρ), e.g. albedo=(0.8, 0.8, 0.8)")
    try:
        rho = np.array(albedo, dtype=np.float64)
    except (TypeError, ValueError):
        raise ShgridError(f"albedo must be 3 non-negative numbers or one per point, got {albedo!r}") from None
    if not (rho.shape == (3,) or (rho.ndim == 2 and rho.shape[1] == 3)) or not np.isfinite(rho).all() \
            or (rho < 0).any():
        raise ShgridError(f"albedo must be 3 non-negative numbers or one per point, got shape {rho.shape}")
    rho.setflags(write=False)
    return rho


def _is_default(value, default) -> bool:
    if value is default:
        return True
    if isinstance(value, np.ndarray) or type(value) is not type(default):
        return False
    return value == default
