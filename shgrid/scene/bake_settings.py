"""A bake's settings, as a scene's ``[bake]`` table states them (:class:`BakeSettings`).

They live in the scene stage because the scene file carries them (CONVENTIONS §7) and the scene's
content hash covers them; the bake stage re-exports the class. ``BakeSettings`` is the one place that holds the settings of a scene's ``[bake]`` table
(CONVENTIONS §7), their defaults and their validation, wherever they come from: a TOML table
(:meth:`BakeSettings.from_table`), the command line (:meth:`BakeSettings.with_overrides` with
``cli=True``) or Python (the constructor, ``dataclasses.replace``). Every value is parsed by the
same function per setting, so a face size of 0 is refused with the same words from all three;
only the name in front differs (``scene.toml: bake.face_size``, ``--face-size``,
``BakeSettings.face_size``).

Everything in ``BakeSettings`` changes the result and is recorded in the volume's metadata;
``shgrid.bake.RunOptions`` (brick size, saved cube maps, progress bars, checkpoint, Dask) do not.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
from dataclasses import dataclass
from typing import ClassVar

from ..core.errors import ShgridError
from .schema import show, type_name

MAX_FACE_SIZE = 4096
MAX_SEED = 2**32 - 1          # the kernels' counter-based random numbers take a 32-bit seed
VISIBILITY_SIZE = 8           # octahedral distance map per probe (leak="visibility"): 8 x 8 texels
MAX_VISIBILITY_SIZE = 64
# shgrid.bake.RunOptions's fields, named when one is given as a setting (tests pin the two together).
RUN_OPTION_NAMES = ("brick_probes", "save_cubemaps", "cubemap_probes", "progress", "checkpoint", "resume",
                    "keep_checkpoint", "dask", "reproducible")


# --- one parser per setting: value, fail(message) -> the value to keep ------------------------


def _integer(value, fail, lo: int, hi: int | None = None) -> int:
    if isinstance(value, bool) or not (isinstance(value, int) or (isinstance(value, float) and value.is_integer())):
        fail(f"must be a whole number, got {type_name(value)} {show(value)}")
    n = int(value)
    if n < lo or (hi is not None and n > hi):
        fail(f"must be {f'at least {lo}' if hi is None else f'from {lo} to {hi}'}, got {n}")
    return n


def _number(value, fail, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        fail(f"must be {what}, got {type_name(value)} {show(value)}")
    if not math.isfinite(value):
        fail(f"must be finite, got {value}")
    return float(value)


def _bounces(value, fail):
    if isinstance(value, str):
        if value == "auto":
            return "auto"
        fail(f'must be a whole number of bounces or "auto", got "{value}"')
    return _integer(value, fail, 0)


def _backface_threshold(value, fail) -> float:
    v = _number(value, fail, "a fraction in [0, 1]")
    if not 0 <= v <= 1:
        fail(f"must be a fraction in [0, 1], got {v:g}")
    return v


def _boolean(value, fail) -> bool:
    if not isinstance(value, bool):
        fail(f"must be true or false, got {type_name(value)} {show(value)}")
    return value


def _tolerance(value, fail) -> float:
    v = _number(value, fail, "a positive fraction")
    if not v > 0:
        fail(f"must be a positive fraction (0.001 = 0.1 %), got {v:g}")
    return v


_PARSERS = {
    "face_size": lambda v, fail: _integer(v, fail, 1, MAX_FACE_SIZE),
    "bounces": _bounces,
    "texel_samples": lambda v, fail: _integer(v, fail, 1),
    "light_samples": lambda v, fail: _integer(v, fail, 1),
    "seed": lambda v, fail: _integer(v, fail, 0, MAX_SEED),
    "backface_threshold": _backface_threshold,
    "tolerance": _tolerance,
    "max_bounces": lambda v, fail: _integer(v, fail, 1),
    "visibility_size": lambda v, fail: _integer(v, fail, 0, MAX_VISIBILITY_SIZE),
    "relocate": _boolean,
}


def _parse(values: dict, label) -> dict:
    """Each value through its setting's parser; errors read ``f"{label(key)} {problem}"``."""
    out = {}
    for key, value in values.items():
        def fail(message, key=key):
            raise ShgridError(f"{label(key)} {message}")

        out[key] = _PARSERS[key](value, fail)
    return out


def cli_option(key: str) -> str:
    """The command-line option of a setting: ``face_size`` -> ``--face-size``."""
    return "--" + key.replace("_", "-")


@dataclass(frozen=True)
class BakeSettings:
    """Settings of one bake: everything here changes the volume and goes into its metadata.

    Defaults are those of CONVENTIONS §7 ``[bake]``. Constructing one validates it (a
    :class:`~shgrid.core.errors.ShgridError` names the setting); whole floats become ints.

    Attributes
    ----------
    face_size : int
        S: cube-map face size of a probe capture, texels, 1 to 4096.
    bounces : int or "auto"
        Surface reflections between emitter and probe (0 = emitters and sky only); ``"auto"``
        iterates until the volume changes by less than ``tolerance``.
    texel_samples : int
        K: K x K stratified rays per texel.
    light_samples : int
        Shadow rays per hit point for emissive surfaces and for the sky.
    seed : int
        Seed of every random choice of the bake, 0 to 2**32 - 1.
    backface_threshold : float
        Probes seeing a larger fraction of back faces are invalid.
    tolerance : float
        ``"auto"`` bounces stop when the volume changes by less than this fraction.
    max_bounces : int
        ``"auto"`` stops here at the latest.
    visibility_size : int
        O: O x O octahedral distance map per probe (0 = none); not a ``[bake]`` key.
    relocate : bool
        Move probes inside geometry or too close to a surface, within their cell, to where they
        see the fewest back faces, before the capture (:mod:`shgrid.bake.relocate`; the volume's
        ``relocation`` layer holds the offsets).
    """

    face_size: int = 32
    bounces: int | str = "auto"
    texel_samples: int = 1
    light_samples: int = 1
    seed: int = 0
    backface_threshold: float = 0.25
    tolerance: float = 1e-3
    max_bounces: int = 64
    visibility_size: int = VISIBILITY_SIZE
    relocate: bool = True

    # The keys a scene's [bake] table may hold, in the order the docs and summaries list them.
    TABLE_KEYS: ClassVar[tuple] = ("face_size", "bounces", "texel_samples", "light_samples", "seed",
                                   "backface_threshold", "tolerance", "max_bounces", "relocate")

    def __post_init__(self):
        values = _parse(dataclasses.asdict(self), lambda key: f"BakeSettings.{key}")
        for key, value in values.items():
            object.__setattr__(self, key, value)

    @classmethod
    def from_table(cls, table, where: str, keypath: str = "bake") -> "BakeSettings":
        """The settings of a TOML ``[bake]`` table (None: the defaults).

        Parameters
        ----------
        table : dict or None
            The table as ``tomllib`` read it (or a scene's validated ``bake`` dict).
        where : str
            The file, named first in every error.
        keypath : str
            The table's key path in that file.

        Raises
        ------
        ShgridError
            ``f"{where}: {keypath}.KEY ..."``: an unknown key (with "did you mean"), a wrong type,
            a value out of range.
        """
        if table is None:
            return cls()
        if not isinstance(table, dict):
            raise ShgridError(f"{where}: {keypath} must be a table ([{keypath}]), got {type_name(table)} {show(table)}")
        allowed = cls.TABLE_KEYS
        for key in table:
            if key not in allowed:
                close = difflib.get_close_matches(key, list(allowed), n=1, cutoff=0.6)
                hint = f'; did you mean "{close[0]}"?' if close else ""
                raise ShgridError(f"{where}: {keypath}.{key} is not a key of [bake]{hint} "
                                  f"([bake] takes: {', '.join(allowed)})")
        return cls(**_parse(table, lambda key: f"{where}: {keypath}.{key}"))

    @classmethod
    def from_scene(cls, scene, **overrides) -> "BakeSettings":
        """The scene's ``[bake]`` (raw or already validated) with ``overrides`` (None = keep)."""
        return cls.from_table(scene.bake, where=scene.path).with_overrides(overrides)

    def with_overrides(self, overrides: dict, cli: bool = False) -> "BakeSettings":
        """A copy with ``overrides`` applied; None values keep the setting.

        With ``cli=True`` errors name the command-line option (``--face-size must be ...``) and
        ``bounces`` may be the text of a whole number, as argparse leaves it.
        """
        fields = {f.name for f in dataclasses.fields(self)}
        given = {k: v for k, v in overrides.items() if v is not None}
        for key in given:
            if key not in fields:
                if key in RUN_OPTION_NAMES:
                    raise ShgridError(f"{key} is a run option (RunOptions), not a bake setting: it does not change "
                                      "the volume; pass it to bake() in RunOptions")
                close = difflib.get_close_matches(key, sorted(fields), n=1, cutoff=0.6)
                hint = f'; did you mean "{close[0]}"?' if close else ""
                raise ShgridError(f"{key} is not a bake setting{hint} (settings: {', '.join(fields)})")
        if cli and isinstance(given.get("bounces"), str) and re.fullmatch(r"[+-]?\d+", given["bounces"]):
            given["bounces"] = int(given["bounces"])
        label = cli_option if cli else (lambda key: f"BakeSettings.{key}")
        return dataclasses.replace(self, **_parse(given, label))

    def table(self) -> dict:
        """The ``[bake]`` keys and their values: what a scene file can set."""
        return {k: getattr(self, k) for k in self.TABLE_KEYS}

    def meta(self) -> dict:
        """Every setting, in field order: the ``settings`` of the volume's metadata."""
        return dataclasses.asdict(self)
