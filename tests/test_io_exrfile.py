"""Tests of shgrid.io.exrfile: OpenEXR channels in and out, and the refusal of bad files (one line each)."""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np
import OpenEXR
import pytest

from shgrid.io import exr, exrfile
from shgrid.core.errors import OutOfSpaceError, ShgridError, ShgridWarning

from conftest import file_size_limit

DATA = Path(__file__).parent / "data"
OPENEXR_IMAGES = DATA / "openexr-images"
DAMAGED = sorted((OPENEXR_IMAGES / "damaged").iterdir())


def _rng(seed=0):
    return np.random.default_rng(seed)


def _random_cube(size=8, seed=0):
    return _rng(seed).uniform(0.01, 10.0, size=(6, size, size, 3)).astype(np.float32)


def _write_channels(path, channels, **header):
    """Write arbitrary channels with the bindings directly (for files shgrid itself never writes)."""
    hdr = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    hdr.update(header)
    OpenEXR.File(hdr, {k: np.ascontiguousarray(v) for k, v in channels.items()}).write(str(path))


def _assert_one_line(err, path):
    msg = str(err.value)
    assert "\n" not in msg and "\r" not in msg, msg
    assert msg.startswith(str(path)), msg


def test_write_strided_input(tmp_path):
    # The bindings write non-contiguous planes scrambled; write_rgb must make them contiguous.
    big = _rng(3).uniform(size=(8, 16, 5)).astype(np.float32)
    view = big[:, :, 1:4]
    path = tmp_path / "strided.exr"
    exr.write_rgb(path, view)
    np.testing.assert_array_equal(exr.read_rgb(path)[0], view)


def test_write_float64_and_header_extra(tmp_path):
    path = tmp_path / "f64.exr"
    image = _rng(4).uniform(size=(4, 8, 3))
    exr.write_rgb(path, image, header_extra={"owner": "shgrid tests"})
    rgb, header = exr.read_rgb(path)
    assert header["owner"] == "shgrid tests"
    np.testing.assert_allclose(rgb, image.astype(np.float32))


def test_data_window_is_the_image(tmp_path):
    path = tmp_path / "offset.exr"
    plane = _rng(7).uniform(size=(3, 5)).astype(np.float32)
    window = (np.array([10, 20], np.int32), np.array([14, 22], np.int32))
    _write_channels(path, {"R": plane, "G": plane, "B": plane}, dataWindow=window)
    rgb, _ = exr.read_rgb(path)
    assert rgb.shape == (3, 5, 3)
    np.testing.assert_array_equal(rgb[..., 1], plane)


def test_y_channel_read_as_grey_and_uint_as_float(tmp_path):
    y = _rng(8).uniform(size=(4, 8)).astype(np.float32)
    path = tmp_path / "grey.exr"
    _write_channels(path, {"Y": y})
    rgb, _ = exr.read_rgb(path)
    np.testing.assert_array_equal(rgb, np.repeat(y[..., None], 3, axis=-1))
    path = tmp_path / "uint.exr"
    u = np.arange(32, dtype=np.uint32).reshape(4, 8)
    _write_channels(path, {"R": u, "G": u, "B": u, "A": y})
    rgb, _ = exr.read_rgb(path)
    assert rgb.dtype == np.float32
    np.testing.assert_array_equal(rgb[..., 2], u.astype(np.float32))


@pytest.mark.parametrize("path", DAMAGED, ids=[p.name[:60] for p in DAMAGED])
def test_damaged_files_refused(path, capfd):
    with pytest.raises(ShgridError) as err:
        exr.read_rgb(path)
    _assert_one_line(err, path)
    # The library's own diagnostics (stdout and stderr) are captured, not shown.
    out, errout = capfd.readouterr()
    assert out == "" and errout == "", (out, errout)
    for reader in (exr.read_cubemap, exr.read_latlong, exr.read_environment):
        with pytest.raises(ShgridError):
            reader(path)


def test_damaged_folder_is_not_empty():
    assert len(DAMAGED) >= 12


def test_pixel_failure_message_names_the_library_error(capfd):
    path = OPENEXR_IMAGES / "damaged" / "openexr_2.2.0_memory_allocation_error_1_exr"
    with pytest.raises(
        ShgridError, match=r"cannot read OpenEXR file \(EXR_ERR_[A-Z_]+: .*\); the file is damaged or truncated"
    ):
        exr.read_rgb(path)
    assert capfd.readouterr() == ("", "")


def test_random_bytes_not_exr(tmp_path):
    path = tmp_path / "noise.exr"
    path.write_bytes(_rng(10).integers(0, 256, 1000, dtype=np.uint8).tobytes())
    with pytest.raises(ShgridError, match=re.escape(str(path)) + r": not an OpenEXR file \(bad magic number\)"):
        exr.read_rgb(path)


def test_magic_then_garbage(tmp_path, capfd):
    path = tmp_path / "garbage.exr"
    path.write_bytes(exr.EXR_MAGIC + _rng(11).integers(0, 256, 2000, dtype=np.uint8).tobytes())
    with pytest.raises(ShgridError, match=r"garbage\.exr: cannot read OpenEXR file \(.*\); the file is damaged") as err:
        exr.read_rgb(path)
    _assert_one_line(err, path)
    assert capfd.readouterr() == ("", "")


def test_envmap_attribute_of_unknown_type(tmp_path):
    # A damaged attribute: the type name "envmap" altered, so the bindings give an opaque object.
    good = tmp_path / "good.exr"
    exr.write_latlong(good, np.ones((4, 8, 3)))
    data = good.read_bytes()
    assert data.count(b"envmap\x00envmap\x00") == 1
    path = tmp_path / "opaque.exr"
    path.write_bytes(data.replace(b"envmap\x00envmap\x00", b"envmap\x00envm=p\x00"))
    with pytest.raises(
        ShgridError, match=r"opaque\.exr: unknown envmap attribute .*; expected cube or latlong .*the file may be damaged"
    ) as err:
        exr.read_environment(path)
    _assert_one_line(err, path)


def test_header_text_not_utf8(tmp_path, capfd):
    good = tmp_path / "good.exr"
    exr.write_rgb(good, np.ones((4, 8, 3)), header_extra={"owner": "abcdefgh"})
    path = tmp_path / "badtext.exr"
    path.write_bytes(good.read_bytes().replace(b"abcdefgh", b"ab\xff\xfe\xfdfgh"))
    with pytest.raises(
        ShgridError, match=r"badtext\.exr: cannot read OpenEXR file \(a header attribute is not valid UTF-8 text"
    ) as err:
        exr.read_rgb(path)
    _assert_one_line(err, path)
    assert capfd.readouterr() == ("", "")


def test_unexpected_exception_becomes_one_line(tmp_path, monkeypatch):
    path = tmp_path / "cube.exr"
    exr.write_cubemap(path, _random_cube(size=2))

    def explode(p):
        raise IndexError("something nobody foresaw")

    monkeypatch.setattr(exrfile, "_library_read", explode)
    with pytest.raises(
        ShgridError, match=r"cube\.exr: cannot read OpenEXR file \(IndexError: something nobody foresaw\)"
    ):
        exr.read_cubemap(path)


def test_missing_file(tmp_path):
    path = tmp_path / "nowhere.exr"
    with pytest.raises(ShgridError, match=re.escape(str(path)) + r": no such file; check the path"):
        exr.read_rgb(path)


def test_directory_refused(tmp_path):
    with pytest.raises(ShgridError, match=r": is a folder, not an OpenEXR file"):
        exr.read_rgb(tmp_path)


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0, reason="root reads any file")
def test_unreadable_file(tmp_path):
    path = tmp_path / "secret.exr"
    exr.write_rgb(path, np.ones((2, 4, 3)))
    path.chmod(0)
    with pytest.raises(ShgridError, match=r"secret\.exr: not readable \(permission denied\)"):
        exr.read_rgb(path)


def test_too_many_pixels(tmp_path, monkeypatch):
    path = tmp_path / "big.exr"
    exr.write_rgb(path, np.ones((20, 40, 3)))
    monkeypatch.setattr(exrfile, "MAX_PIXELS", 100)
    with pytest.raises(ShgridError, match=r"big\.exr: image is 40x20 \(800 pixels\), more than shgrid reads \(100\)"):
        exr.read_rgb(path)


def test_no_rgb_channels(tmp_path):
    path = tmp_path / "depth.exr"
    _write_channels(path, {"Z": np.ones((4, 8), np.float32)})
    with pytest.raises(
        ShgridError, match=r"depth\.exr: no R, G, B channels \(channels found: Z\); shgrid needs R, G and B"
    ):
        exr.read_rgb(path)


def test_luminance_chroma_refused(tmp_path):
    path = tmp_path / "yc.exr"
    plane = np.ones((4, 8), np.float32)
    _write_channels(path, {"Y": plane, "RY": plane, "BY": plane})
    with pytest.raises(ShgridError, match=r"yc\.exr: is a luminance/chroma image \(Y, RY, BY channels\)"):
        exr.read_rgb(path)


def test_partial_rgb_channels(tmp_path):
    path = tmp_path / "rg.exr"
    _write_channels(path, {"R": np.ones((4, 8), np.float32), "G": np.ones((4, 8), np.float32)})
    with pytest.raises(ShgridError, match=r"no R, G, B channels \(channels found: G, R\)"):
        exr.read_rgb(path)


def test_half_overflow_warns(tmp_path):
    path = tmp_path / "hot.exr"
    image = np.ones((2, 4, 3), np.float32)
    image[0, 0, 0] = 1e6
    with pytest.warns(ShgridWarning, match=r"hot\.exr: 1 value\(s\) exceed the half-float range"):
        exr.write_rgb(path, image, half=True)


def test_atomic_write_keeps_previous_file(tmp_path, monkeypatch):
    path = tmp_path / "out.exr"
    exr.write_latlong(path, np.ones((4, 8, 3)))
    before = path.read_bytes()

    class FailingFile:
        def __init__(self, header, channels):
            pass

        def write(self, target):
            with open(target, "wb") as f:  # a half-written file, then the failure
                f.write(exr.EXR_MAGIC + b"partial")
            raise RuntimeError("No space left on device")

    monkeypatch.setattr(exrfile.OpenEXR, "File", FailingFile)
    with pytest.raises(  # the library's message ends in the system's: the one line of a full disk
        ShgridError, match=r"out\.exr: no space left on the device: it needs about [\d,]+ bytes .* are free on its "
    ):
        exr.write_latlong(path, np.zeros((4, 8, 3)))
    assert path.read_bytes() == before
    assert sorted(os.listdir(tmp_path)) == ["out.exr"]


def test_atomic_output_removes_temporary_on_error(tmp_path):
    path = tmp_path / "x.exr"
    with pytest.raises(KeyError):
        with exr.atomic_output(path) as tmp:
            assert os.path.dirname(tmp) == str(tmp_path) and tmp.endswith(".exr")
            Path(tmp).write_bytes(b"junk")
            raise KeyError("boom")
    assert os.listdir(tmp_path) == []


def test_write_replaces_and_leaves_nothing_else(tmp_path):
    path = tmp_path / "out.exr"
    exr.write_cubemap(path, np.zeros((6, 2, 2, 3)))
    exr.write_cubemap(path, np.ones((6, 2, 2, 3)))
    np.testing.assert_array_equal(exr.read_cubemap(path), 1.0)
    assert os.listdir(tmp_path) == ["out.exr"]


def test_missing_output_folder(tmp_path):
    path = tmp_path / "no" / "such" / "dir" / "out.exr"
    with pytest.raises(ShgridError, match=r"out\.exr: output folder .*dir does not exist; create it first"):
        exr.write_cubemap(path, np.zeros((6, 2, 2, 3)))


def test_output_path_is_a_folder(tmp_path):
    with pytest.raises(ShgridError, match=r": is a folder; give the path of a file to write"):
        exr.write_latlong(tmp_path, np.zeros((2, 4, 3)))


@pytest.mark.parametrize(
    "writer, shape, match",
    [
        (exr.write_cubemap, (6, 2, 3, 3), r"cube map to write has shape \(6, 2, 3, 3\), expected \(6, S, S, 3\)"),
        (exr.write_cubemap, (5, 2, 2, 3), r"cube map to write has shape \(5, 2, 2, 3\)"),
        (exr.write_latlong, (4, 8), r"image to write has shape \(4, 8\) and dtype float64, expected \(H, W, 3\)"),
        (exr.write_rgb, (4, 8, 4), r"image to write has shape \(4, 8, 4\)"),
    ],
)


def test_write_shape_errors(tmp_path, writer, shape, match):
    with pytest.raises(ShgridError, match=match):
        writer(tmp_path / "bad.exr", np.zeros(shape))
    assert os.listdir(tmp_path) == []


def test_a_file_size_limit_is_one_line_naming_the_exr_and_its_bytes(tmp_path):
    # The library fails its own way (RuntimeError "... File too large."), translated into the one line.
    path = tmp_path / "big.exr"
    image = _rng(5).uniform(size=(64, 64, 3)).astype(np.float32)
    exr.write_rgb(path, image)
    before = path.read_bytes()
    with file_size_limit(4096), pytest.raises(OutOfSpaceError) as err:
        exr.write_rgb(path, image)
    _assert_one_line(err, path)
    # 64 x 64 x 3 float32 planes (49,152 bytes), with the header and offset table counted.
    assert re.search(r": file too large for this process's file-size limit: it needs about 53,760 bytes \(52\.5 KiB\) "
                     r"and the limit \(ulimit -f\) is 4,096 bytes", str(err.value)), err.value
    assert path.read_bytes() == before and os.listdir(tmp_path) == ["big.exr"]


def test_a_full_disk_under_the_library_is_one_line_with_the_free_space(tmp_path, monkeypatch, capfd):
    import collections
    import shutil

    class FullDisk:  # what the OpenEXR writer raises when write() answers ENOSPC, after a first chunk
        def __init__(self, header, channels):
            pass

        def write(self, path):
            with open(path, "wb") as f:
                f.write(b"v/1\x01" + bytes(1000))
            raise RuntimeError(f'Failed to write pixel data to image file "{path}". No space left on device.')

    usage = collections.namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda p: usage(10**9, 10**9 - 512, 512))
    monkeypatch.setattr(exrfile.OpenEXR, "File", FullDisk)
    path = tmp_path / "cube.exr"
    with pytest.raises(OutOfSpaceError) as err:
        exr.write_cubemap(path, _random_cube(size=2))
    _assert_one_line(err, path)
    assert str(err.value).endswith(" and 512 bytes are free on its file system; free space in "
                                   f"{tmp_path} (or write the file elsewhere), then run the command again"), err.value
    assert ": no space left on the device: it needs about " in str(err.value)
    assert os.listdir(tmp_path) == []
