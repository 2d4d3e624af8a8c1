"""The probe record (shgrid/volume/record.py ↔ kernels/volume_sample.h): one layout, handed to the kernels."""

import numpy as np
import pytest

from shgrid.core import cl, sh
from shgrid.core.errors import ShgridError
from shgrid.volume import PROBE_RECORD, probe_records
from shgrid.volume.query import query_defines
from shgrid.volume.record import RECORD_ALIGN, kernel_defines


def test_records_hold_the_coefficients_where_the_layout_says(rng):
    c = rng.standard_normal((7, 9, 3))
    v = rng.random(7)
    rec = probe_records(c, v)
    assert rec.shape == (7, 32) and rec.dtype == np.float32 and rec.ctypes.data % RECORD_ALIGN == 0
    d = kernel_defines()
    for channel, name in enumerate(("RED", "GREEN", "BLUE")):
        start = d[f"VOLUME_RECORD_{name}"]
        np.testing.assert_array_equal(rec[:, start:start + 8], c[:, :8, channel].astype(np.float32), err_msg=name)
    tail = d["VOLUME_RECORD_TAIL"]
    np.testing.assert_array_equal(rec[:, tail:tail + 3], c[:, 8].astype(np.float32))
    np.testing.assert_array_equal(rec[:, tail + 3], v.astype(np.float32))  # the float4 (R8, G8, B8, validity)
    assert (rec[:, tail + 4:] == 0).all()
    assert d["VOLUME_RECORD"] * 4 == PROBE_RECORD.itemsize == 128


def test_kernels_refuse_to_build_without_the_layout():
    no_record = {k: v for k, v in query_defines().items() if not k.startswith("VOLUME_RECORD")}
    with pytest.raises(ShgridError, match=r"volume_sample\.h: VOLUME_RECORD\* missing: build through shgrid\.core\.cl"):
        cl.kernel("query.cl", "query", no_record)
    with pytest.raises(ShgridError, match=r"query\.cl: QUERY_POINTS_PER_ITEM missing: build through shgrid\.core\.cl"):
        cl.kernel("query.cl", "query", {**sh.kernel_defines(), **kernel_defines()})


def test_half_records_are_the_float32_records_rounded(rng):
    c = rng.standard_normal((30, 9, 3)) * 100
    v = rng.uniform(0, 1, 30)
    full = probe_records(c, v)
    half = probe_records(c, v, half=True)
    assert half.dtype == np.float16 and half.shape == full.shape and half.ctypes.data % 128 == 0
    assert half[0].nbytes == 64
    np.testing.assert_array_equal(half, full.astype(np.float16))
    assert kernel_defines(half=True) == {**kernel_defines(), "VOLUME_RECORD_HALF": 1}
