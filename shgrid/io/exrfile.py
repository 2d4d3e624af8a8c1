"""The hardened OpenEXR binding: one file's channels in and out (CONVENTIONS §3, §6).

Every problem with an input file is a :class:`~shgrid.core.errors.ShgridError` whose one-line message
starts with the path, says what is wrong and how to fix it. Damaged files (fuzzer finds,
truncations, bogus headers) are refused the same way: any exception from the OpenEXR library is
converted, and what the C library prints on the process's stderr while it runs is captured
(:mod:`shgrid.io.capture`), so the user sees only shgrid's one line. Sizes are checked from the
header alone before any pixel is allocated, and the library's own image and tile limits are
tightened while it parses.

Writes are atomic (:func:`atomic_output`): a temporary file in the destination folder, then
``os.replace``; a failed write leaves any previous file untouched and no temporary behind.

The environment-map layouts built on these reads (cube maps, lat-long maps, crosses, angular maps)
are in :mod:`shgrid.io.envmap`.
"""

from __future__ import annotations

import contextlib
import functools
import os
import re
import warnings

import numpy as np
import OpenEXR

from ..core.errors import ShgridError, ShgridWarning
from ..core.fileio import atomic_output
from .capture import captured_output, one_line
from .files import MAX_PIXELS, check_input_file, read_prefix

__all__ = [
    "EXR_MAGIC",
    "MAX_PIXELS",
    "atomic_output",
    "envmap_attribute",
    "read_channels",
    "read_rgb",
    "write_channels",
    "write_cubemap",
    "write_latlong",
    "write_rgb",
]

EXR_MAGIC = bytes((0x76, 0x2F, 0x31, 0x01))

# Limits handed to the library before it parses a header, so that a bogus header cannot make it
# allocate gigabytes. Per dimension: a cube map of S = 8192 is 49152 tall.
_LIB_MAX_IMAGE = (65536, 65536)
_LIB_MAX_TILE = (8192, 8192)

_PIXEL_FAILURE = "Exception raised reading pixel data"


# --- talking to the library -----------------------------------------------------------------


@contextlib.contextmanager
def _size_limits():
    """Cap the image and tile sizes the library accepts (restored afterwards)."""
    try:
        old_image = tuple(OpenEXR.getMaxImageSize())
        old_tile = tuple(OpenEXR.getMaxTileSize())
    except Exception:  # bindings without the call: rely on our own data-window check
        yield
        return

    def stricter(old, new):
        # 0 means "no limit" to the library.
        return tuple(n if o == 0 else min(o, n) for o, n in zip(old, new))

    try:
        OpenEXR.setMaxImageSize(*stricter(old_image, _LIB_MAX_IMAGE))
        OpenEXR.setMaxTileSize(*stricter(old_tile, _LIB_MAX_TILE))
        yield
    finally:
        with contextlib.suppress(Exception):
            OpenEXR.setMaxImageSize(*old_image)
            OpenEXR.setMaxTileSize(*old_tile)


def _library_detail(error: BaseException | None, captured: str, path: str) -> str:
    """The most useful line of what the library said, made one line and free of the path."""
    lines = [ln.strip() for ln in captured.splitlines() if ln.strip()]
    # 1. The core library's own diagnosis: "<path>: (EXR_ERR_...) message".
    for ln in lines:
        m = re.search(r"\((EXR_ERR_[A-Z_]+)\)\s*(.*)", ln)
        if m:
            return one_line(f"{m.group(1)}: {m.group(2)}", path)
    # 2. The bindings' report of a failed pixel read: "Warning: Exception raised ... - message".
    for ln in lines:
        if _PIXEL_FAILURE in ln:
            return one_line(ln.split(" - ", 1)[-1], path)
    # 3. The exception's own message.
    if isinstance(error, UnicodeError):
        return one_line(f"a header attribute is not valid UTF-8 text: {error}", path)
    if error is not None:
        msg = str(error).strip().splitlines()
        if msg:
            return one_line(msg[0], path)
        return type(error).__name__
    return one_line(lines[0], path) if lines else "unknown error"


def _damaged(path: str, detail: str) -> ShgridError:
    return ShgridError(
        f"{path}: cannot read OpenEXR file ({detail}); the file is damaged or truncated, "
        "export or copy it again"
    )


def _check_file(path: str) -> None:
    """Exists, is a readable regular file, and starts with the OpenEXR magic number."""
    check_input_file(path, "an OpenEXR file", "an .exr file")
    magic = read_prefix(path, 4)
    if magic != EXR_MAGIC:
        what = "empty file" if not magic else "bad magic number"
        raise ShgridError(
            f"{path}: not an OpenEXR file ({what}); give an .exr image "
            "(shgrid.io.envmap also reads Radiance .hdr and PFM files)"
        )


def _window_size(header: dict, path: str) -> tuple[int, int]:
    """(width, height) of the data window, checked against :data:`MAX_PIXELS`."""
    try:
        lo, hi = header["dataWindow"]
        x0, y0 = (int(v) for v in lo)
        x1, y1 = (int(v) for v in hi)
    except Exception:
        raise _damaged(path, "no usable dataWindow attribute") from None
    width, height = x1 - x0 + 1, y1 - y0 + 1
    if width < 1 or height < 1:
        raise ShgridError(
            f"{path}: the image is empty (data window {width}x{height}); the file has no pixels to read"
        )
    if width * height > MAX_PIXELS:
        raise ShgridError(
            f"{path}: image is {width}x{height} ({width * height} pixels), more than shgrid reads "
            f"({MAX_PIXELS}); downsample the image first"
        )
    return width, height


def _channel_names(header: dict) -> list[str]:
    out = []
    for c in header.get("channels", []) or []:
        out.append(getattr(c, "name", None) or str(c))
    return out


def _check_header(header: dict, path: str, rgb: bool = True) -> tuple[int, int]:
    storage = header.get("type")
    if storage is not None and storage in (OpenEXR.deepscanline, OpenEXR.deeptile):
        raise ShgridError(f"{path}: is a deep OpenEXR image; shgrid reads flat images, flatten it first")
    width, height = _window_size(header, path)
    if not rgb:
        return width, height
    names = _channel_names(header)
    if "Y" in names and not {"R", "G", "B"} <= set(names) and ({"RY", "BY"} & set(names)):
        raise ShgridError(
            f"{path}: is a luminance/chroma image (Y, RY, BY channels); shgrid reads R, G, B, "
            "convert it to RGB first"
        )
    if not ({"R", "G", "B"} <= set(names) or "Y" in names):
        # Names come from the file: escape control characters so that the message stays one line.
        shown = [ascii(n)[1:-1] for n in names[:12]] + (["..."] if len(names) > 12 else [])
        found = ", ".join(shown) if names else "none"
        raise ShgridError(
            f"{path}: no R, G, B channels (channels found: {found}); shgrid needs R, G and B "
            "(or a single Y channel for grey)"
        )
    return width, height


def _library_read(path: str):
    """Header-only parse, our checks, then the full read; returns (rgb, header)."""
    channels, header, width, height = _library_read_channels(path, rgb=True)
    return _assemble(channels, header, width, height, path), header


def _library_read_channels(path: str, rgb: bool):
    """Header-only parse, our checks, then the full read; returns (channels, header, W, H)."""
    # Step 1: the header alone, so that sizes are checked before any pixel is allocated.
    error = None
    with _size_limits(), captured_output() as cap:
        try:
            header = dict(OpenEXR.File(path, separate_channels=True, header_only=True).header())
        except Exception as e:  # any failure of the library is a damaged file
            error = e
    if error is not None:
        raise _damaged(path, _library_detail(error, cap.text, path))
    width, height = _check_header(header, path, rgb=rgb)

    # Step 2: the pixels.
    error = None
    with _size_limits(), captured_output() as cap:
        try:
            f = OpenEXR.File(path, separate_channels=True)
            header = dict(f.header())
            channels = {name: ch.pixels for name, ch in f.channels().items()}
            del f
        except Exception as e:
            error = e
    if error is None and _PIXEL_FAILURE in cap.text:
        error = RuntimeError("pixel data could not be read")
    if error is not None:
        raise _damaged(path, _library_detail(error, cap.text, path))
    return channels, header, width, height


def _assemble(channels: dict, header: dict, width: int, height: int, path: str) -> np.ndarray:
    names = ("R", "G", "B") if all(n in channels for n in "RGB") else ("Y", "Y", "Y")
    planes = []
    for name in names:
        px = channels.get(name)
        if not isinstance(px, np.ndarray) or px.dtype.kind not in "fui":
            raise _damaged(path, f"channel {name} holds no pixel array")
        if px.shape != (height, width):
            size = f"{px.shape[-1]}x{px.shape[0]}" if px.ndim == 2 else str(px.shape)
            raise ShgridError(
                f"{path}: channel {name} is {size}, the image {width}x{height} (sub-sampled channel?); "
                "shgrid needs full-resolution R, G, B"
            )
        planes.append(px)
    return np.stack(planes, axis=-1).astype(np.float32, copy=False)


# --- reading --------------------------------------------------------------------------------


def _refuse_unexpected(reader):
    """Turn any unforeseen exception of a reader into one ShgridError line naming the path.

    Hostile files reach code paths nobody foresaw (attribute objects whose repr() fails, ...);
    the user must still see one line, never a traceback.
    """

    @functools.wraps(reader)
    def wrapper(path, *args, **kwargs):
        try:
            return reader(path, *args, **kwargs)
        except ShgridError:
            raise
        except MemoryError:
            raise ShgridError(
                f"{os.fspath(path)}: not enough memory to read the image; free memory or use a smaller image"
            ) from None
        except Exception as e:
            p = os.fspath(path)
            raise _damaged(p, one_line(f"{type(e).__name__}: {e}", p)) from None

    return wrapper


@_refuse_unexpected
def read_rgb(path):
    """Read the R, G, B channels of an OpenEXR file.

    Alpha and any other channels are ignored; a file with a single ``Y`` (luminance) channel and no
    R, G, B is read as grey (R = G = B = Y). Scanline and tiled files are read (level 0 of
    mip-mapped and rip-mapped files); of a multi-part file, the first part. The image is the data
    window, whatever the display window.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    rgb : ndarray, shape (H, W, 3), float32
        Row 0 is the top of the data window. Half, float and uint pixels all become float32.
    header : dict
        The file's header attributes as the OpenEXR bindings give them (``envmap``,
        ``dataWindow``, ``channels``, ...).

    Raises
    ------
    ShgridError
        The file is missing, unreadable, not an OpenEXR file, damaged or truncated, too large
        (over :data:`MAX_PIXELS` pixels), deep, or has no R, G, B (or Y) channels. The message is
        one line that starts with the path.
    """
    path = os.fspath(path)
    _check_file(path)
    return _library_read(path)


@_refuse_unexpected
def read_channels(path):
    """Read every channel of a flat OpenEXR file with the same validation as :func:`read_rgb`.

    Returns
    -------
    channels : dict of str → ndarray, shape (H, W), the file's pixel type
    header : dict
        The header attributes as the OpenEXR bindings give them.
    """
    path = os.fspath(path)
    _check_file(path)
    channels, header, _, _ = _library_read_channels(path, rgb=False)
    return channels, header


def envmap_attribute(header: dict, path) -> str | None:
    """'cube', 'latlong' or None (no ``envmap`` attribute). ENVMAP_LATLONG is 0: never test truthiness."""
    value = header.get("envmap")
    if value is None:
        return None
    # The value comes from the file: a damaged one can hold an object whose == or repr() fails.
    with contextlib.suppress(Exception):
        if value == OpenEXR.ENVMAP_CUBE:
            return "cube"
        if value == OpenEXR.ENVMAP_LATLONG:
            return "latlong"
    raise ShgridError(
        f"{os.fspath(path)}: unknown envmap attribute {_safe_repr(value)}; expected cube or latlong "
        "(or no envmap attribute); the file may be damaged"
    )


def _safe_repr(value) -> str:
    try:
        text = repr(value)
    except Exception:
        return f"<unreadable {type(value).__name__}>"
    return one_line(ascii(text)[1:-1], "")[:80]


# --- writing --------------------------------------------------------------------------------


def write_rgb(path, rgb, header_extra=None, half=False):
    """Write an RGB image atomically: scanline, ZIP compression, channels R, G, B.

    Parameters
    ----------
    path : str or os.PathLike
        Destination; its folder must exist. A previous file is replaced only once the new one is
        complete.
    rgb : array_like, shape (H, W, 3)
        Any real dtype; stored as float32, or half with ``half=True``.
    header_extra : dict, optional
        More header attributes (e.g. ``{"envmap": OpenEXR.ENVMAP_CUBE}``), as the OpenEXR
        bindings take them.
    half : bool
        Store 16-bit half floats (values beyond ±65504 become ±Inf, with a warning).

    Raises
    ------
    ShgridError
        Wrong shape, missing folder, or the library failed to write.
    """
    path = os.fspath(path)
    arr = np.asarray(rgb)
    if arr.ndim != 3 or arr.shape[2] != 3 or arr.shape[0] < 1 or arr.shape[1] < 1 or arr.dtype.kind not in "fiub":
        raise ShgridError(
            f"{path}: image to write has shape {arr.shape} and dtype {arr.dtype}, expected (H, W, 3) real"
        )
    dtype = np.float16 if half else np.float32
    if half:
        with np.errstate(invalid="ignore"):
            big = np.abs(arr.astype(np.float64)) > float(np.finfo(np.float16).max)
            over = int(np.count_nonzero(np.isfinite(arr) & big))
        if over:
            warnings.warn(
                f"{path}: {over} value(s) exceed the half-float range (65504) and are written as Inf; "
                "write float32 instead",
                ShgridWarning,
                stacklevel=2,
            )
    with np.errstate(over="ignore"):
        data = arr.astype(dtype)
    write_channels(path, {name: data[..., i] for i, name in enumerate("RGB")}, header_extra)


def write_channels(path, channels, header_extra=None):
    """Write named (H, W) planes atomically as one scanline, ZIP-compressed OpenEXR image.

    Parameters
    ----------
    path : str or os.PathLike
        Destination; its folder must exist.
    channels : dict of str → ndarray, shape (H, W), float32 or float16
        Channel name → pixels (all the same shape); strided views are made contiguous.
    header_extra : dict, optional
        More header attributes, as the OpenEXR bindings take them.
    """
    path = os.fspath(path)
    # The bindings need C-contiguous planes: a strided view is written scrambled, silently.
    channels = {name: np.ascontiguousarray(px) for name, px in channels.items()}
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    header.update(header_extra or {})

    # The planes uncompressed, the header's attributes and the offset table: about the file's size.
    size = sum(px.nbytes for px in channels.values()) + 8 * len(next(iter(channels.values()), ())) + 4096
    with atomic_output(path, size) as tmp:
        error = None
        with captured_output() as cap:
            try:
                OpenEXR.File(header, channels).write(tmp)
            except Exception as e:
                error = e
        if error is not None:
            detail = _library_detail(error, cap.text, tmp)
            raise ShgridError(
                f"{path}: cannot write OpenEXR file ({detail}); "
                "check that the folder is writable and the disk not full"
            )


def write_cubemap(path, cubemaps, half=False):
    """Write a cube map as one OpenEXR cube-map image (S wide, 6·S tall, ``envmap`` = cube).

    Parameters
    ----------
    path : str or os.PathLike
    cubemaps : array_like, shape (6, S, S, 3)
        Face (``FACES`` order), row, column, RGB, OpenEXR face orientation.
    half : bool
        Store half floats instead of float32.

    Raises
    ------
    ShgridError
        Wrong shape, missing folder, or the write failed (see :func:`write_rgb`).
    """
    arr = np.asarray(cubemaps)
    if arr.ndim != 4 or arr.shape[0] != 6 or arr.shape[1] != arr.shape[2] or arr.shape[3] != 3 or arr.shape[1] < 1:
        raise ShgridError(f"{os.fspath(path)}: cube map to write has shape {arr.shape}, expected (6, S, S, 3)")
    s = arr.shape[1]
    write_rgb(path, arr.reshape(6 * s, s, 3), {"envmap": OpenEXR.ENVMAP_CUBE}, half=half)


def write_latlong(path, image, half=False):
    """Write a lat-long map (``envmap`` = latlong).

    Parameters
    ----------
    path : str or os.PathLike
    image : array_like, shape (H, W, 3)
        Normally W = 2·H (CONVENTIONS §4).
    half : bool
        Store half floats instead of float32.

    Raises
    ------
    ShgridError
        Wrong shape, missing folder, or the write failed (see :func:`write_rgb`).
    """
    write_rgb(path, image, {"envmap": OpenEXR.ENVMAP_LATLONG}, half=half)
