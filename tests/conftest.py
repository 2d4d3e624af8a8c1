"""Shared fixtures and named tolerances for the shgrid suite."""

import contextlib
from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).parent / "data"

# float32 kernel vs float64 reference, relative to the largest coefficient (issue: ≤ 1e-5).
RTOL_PROJECT = 1e-5
# float32 irradiance: ~10 float32 operations on O(1) values.
ATOL_IRRADIANCE_F32 = 2e-6
# float64 identities (three forms of the same polynomial).
ATOL_F64 = 1e-12


@pytest.fixture
def rng(request):
    # Fresh inputs per test, reproducible from the test's name (crc32: str hashes vary per process).
    import zlib

    seed = zlib.crc32(request.node.nodeid.encode())
    return np.random.default_rng(seed)


def random_unit(rng, n):
    v = rng.standard_normal((n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


# --- bakes (tests/test_bake_run.py, tests/test_leak.py) ---------------------------------------

# Monte-Carlo direct light (16 MIS samples per hit, 384 texels per probe at S = 8): measured
# within 0.5 % of the closed forms; 1.5 % leaves room for other seeds without hiding a missed
# or doubled bounce (each is ≥ 3 % here).
RTOL_FURNACE = 0.015


# A 40 m black floor (it reflects nothing) in y = 0 and a 10 W/sr point light 1 m above the origin.
BLACK_FLOOR_AND_LIGHT = """
[[material]]
name = "black"
albedo = [0, 0, 0]
[[object]]
shape = "quad"
corner = [-20, 0, 20]
edge1 = [40, 0, 0]
edge2 = [0, 0, -40]
material = "black"
[[light]]
type = "point"
position = [0, 1, 0]
intensity = [10, 10, 10]
"""

# --- probe volumes (tests/test_volume_*.py, tests/test_export_*.py) ---------------------------


def random_volume(rng, dims=(5, 4, 3), invalid=0.2, partial=0.1, dc=6.0, lo=(-1, 0, 2), hi=(1, 2.5, 3), **kw):
    """A volume of random coefficients (L00 raised by ``dc``), some probes invalid or partly valid."""
    from shgrid.volume import ProbeVolume

    nx, ny, nz = dims
    c = rng.standard_normal((nz, ny, nx, 9, 3))
    c[..., 0, :] += dc
    v = np.where(rng.random((nz, ny, nx)) < invalid, 0.0, 1.0)
    v[rng.random((nz, ny, nx)) < partial] = 0.5
    return ProbeVolume(c, lo, hi, validity=v, **kw)


def random_points(rng, vol, n, margin=0.2):
    """n random positions in the volume's box grown by ``margin`` and n random (unnormalised) normals."""
    lo, hi = np.array(vol.grid.bounds_min), np.array(vol.grid.bounds_max)
    p = rng.uniform(lo - margin, hi + margin, (n, 3))
    return p, rng.standard_normal((n, 3))


# The exports' bound. The float32 query kernel (~1e-7) and the targets' 6-digit constants (three.js
# 0.511664 vs 0.5116634…, at most 2e-6 of a term) stay well inside it, since E ≥ 2 here.
RTOL_EXPORT = 1e-5


def positive_volume(rng, dims=(5, 4, 3), lo=(-1.0, 0.0, 2.0), hi=(1.0, 2.5, 3.0), **kw):
    """An all-valid volume whose irradiance stays in [2, 9] (L00 dominant), so relative errors mean something."""
    from shgrid.volume import ProbeVolume

    nx, ny, nz = dims
    c = 0.4 * rng.standard_normal((nz, ny, nx, 9, 3))
    c[..., 0, :] = 6.0 + rng.uniform(0, 1, (nz, ny, nx, 3))
    return ProbeVolume(c, lo, hi, **kw)


def assert_relative(got, expected, rtol, case):
    err = np.abs(got - expected) / np.abs(expected)
    worst = np.unravel_index(np.argmax(err), err.shape)
    assert err.max() <= rtol, f"{case}: sample {worst[0]} channel {worst[1]}: {got[worst]} vs {expected[worst]}"

# --- the scene stage (tests/test_scene_*.py) ----------------------------------------------------

SCENES = Path(__file__).resolve().parent.parent / "scenes"
# float32 vertices of O(1..40) m scenes compared with float64 expectations.
ATOL_VERTEX = 1e-5
SCENE_FRAME_LINE = "# right-handed, y-up, metres"
WHITE = '[[material]]\nname = "white"\nalbedo = [0.5, 0.5, 0.5]\n'
RED = '[[material]]\nname = "red"\nalbedo = [0.6, 0.1, 0.1]\n'
GRID = "[grid]\nmin = [0, 0, 0]\nmax = [1, 1, 1]\ndims = [2, 2, 2]\n"
BOX = '[[object]]\nshape = "box"\nmin = [0, 0, 0]\nmax = [1, 1, 1]\nmaterial = "white"\n'


def write_scene(tmp_path, body, name="s.toml", frame=True):
    """A TOML scene file ``name`` in ``tmp_path`` (with the frame line unless ``frame=False``)."""
    path = tmp_path / name
    path.write_text((SCENE_FRAME_LINE + "\n" if frame else "") + body)
    return path


def load_quiet(path, **kwargs):
    """load_scene, failing on any ShgridWarning."""
    import warnings

    from shgrid.core.errors import ShgridWarning
    from shgrid.scene import load_scene

    with warnings.catch_warnings():
        warnings.simplefilter("error", ShgridWarning)
        return load_scene(path, **kwargs)


def tri_normals(tris):
    """(v1 − v0) × (v2 − v0), float64, not normalised."""
    t = np.asarray(tris, dtype=np.float64)
    return np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])


def tri_areas(tris):
    return 0.5 * np.linalg.norm(tri_normals(tris), axis=1)


def make_level_module():
    """scenes/make_level.py as a module (its GltfBuilder writes test glTF files)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_level", SCENES / "make_level.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def write_png(path, rgba):
    """An 8-bit PNG of ``rgba`` (H, W, 3 or 4) uint8 (Pillow)."""
    from PIL import Image

    a = np.asarray(rgba, np.uint8)
    Image.fromarray(a, "RGBA" if a.shape[2] == 4 else "RGB").save(path)
    return path


def srgb_to_linear(c):
    """The sRGB decoding formula (IEC 61966-2-1) of 8-bit values, float64: the tests' oracle."""
    c = np.asarray(c, dtype=np.float64) / 255.0
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)

# --- the OpenCL device (tests/test_core_cl.py, tests/test_cli.py) ----------------------------


class ChosenDevice:
    """The OpenCL device this run of the suite uses (``shgrid.core.cl.device()``): tests that
    depend on the machine ask this fixture instead of assuming PoCL's CPU device."""

    def __init__(self, platform, device):
        import pyopencl

        self.name = device.name.strip()
        self.platform = platform.name.strip()
        self.label = f"{self.platform} / {self.name}"  # as ``shgrid devices`` prints it
        self.kind = pyopencl.device_type.to_string(device.type)  # "ALL | CPU", "GPU", ...
        self.is_cpu = bool(device.type & pyopencl.device_type.CPU)
        self.is_pocl = "portable computing language" in self.platform.lower()

    def __repr__(self):
        return f"<{self.label} [{self.kind}]>"


@pytest.fixture(scope="session")
def device():
    from shgrid.core import cl

    d = cl.device()
    return ChosenDevice(d.platform, d)


# --- the Mitsuba probe of tests/data/cbox_probe_mitsuba (projection and CLI tests) -----------

MITSUBA = DATA / "cbox_probe_mitsuba"
# From tests/data/cbox_probe_mitsuba/README.md (independent float64 projection by its authors).
MITSUBA_COEFFS = np.array([
    [1.06131595, 0.73592868, 0.30587564], [0.72072676, 0.56793302, 0.27441647],
    [-0.46327007, -0.31196762, -0.13174622], [-0.61070332, -0.30331577, -0.18101010],
    [-0.75291584, -0.55565919, -0.27565191], [-0.52178595, -0.38305128, -0.18360976],
    [-0.60916181, -0.44897896, -0.20507867], [0.31742650, 0.19184682, 0.09857621],
    [-0.83889576, -0.58357792, -0.29102233],
])
# The six axis normals +x, -x, +y, -y, +z, -z, the rows of the tables below.
AXES = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
# The README's irradiance at AXES (5 digits): what the order-2 coefficients give, and the full
# irradiance (Monte Carlo, standard error about 0.05 %).
MITSUBA_E_SH9 = np.array([
    [0.10659, 0.20264, 0.01178], [1.35649, 0.82343, 0.38225], [2.18892, 1.59498, 0.72755],
    [0.71384, 0.43261, 0.16592], [0.16470, 0.11052, 0.03466], [1.11286, 0.74901, 0.30430],
])
MITSUBA_E_TRUE = np.array([
    [0.15900, 0.24705, 0.03276], [1.41014, 0.86865, 0.40358], [2.15393, 1.57015, 0.71560],
    [0.67938, 0.40728, 0.15381], [0.14967, 0.10300, 0.03075], [1.09796, 0.74149, 0.30040],
])
# float32 projection of the probe vs the README's float64 coefficients (8 decimals).
ATOL_MITSUBA_COEFFS = 2e-6
# The README prints irradiance to 5 digits.
ATOL_MITSUBA_E = 1e-5


# --- child processes (tests that run ``python -m shgrid.cli`` or ``python -c``) --------------

ROOT = Path(__file__).resolve().parent.parent  # the checkout under test


@contextlib.contextmanager
def file_size_limit(nbytes=None):
    """Within the block, this process's file-size limit (RLIMIT_FSIZE, ``ulimit -f``) is ``nbytes``,
    or what the block sets with the function it is given (``set_limit(nbytes)``, e.g. from a hook
    at a chosen point of a bake); the limit is restored when the block ends, before pytest reports
    anything (its output may be a file longer than the limit). Python ignores SIGXFSZ, so a write
    past the limit fails with EFBIG, as on a full disk, instead of killing the process: a real "no
    room" failure, without filling a disk."""
    import signal

    resource = pytest.importorskip("resource")
    assert signal.getsignal(signal.SIGXFSZ) == signal.SIG_IGN
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)

    def set_limit(limit):
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, hard))

    if nbytes is not None:
        set_limit(nbytes)
    try:
        yield set_limit
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))


def child_env(drop=(), **env):
    """This process's environment for a child Python, with the checkout under test first on
    PYTHONPATH (an installed shgrid elsewhere must not answer), ``drop`` removed, ``env`` added."""
    import os

    out = {k: v for k, v in os.environ.items() if k not in drop}
    out["PYTHONPATH"] = os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
    return {**out, **env}


# --- environment images (tests/test_io_*.py) ------------------------------------------------


def random_cube(size=8, seed=0):
    """A (6, size, size, 3) float32 cube map of radiance in [0.01, 10)."""
    return np.random.default_rng(seed).uniform(0.01, 10.0, size=(6, size, size, 3)).astype(np.float32)


def write_faces(pattern, faces):
    """Six face EXRs named by ``pattern`` with ``{face}`` → px, nx, py, ny, pz, nz."""
    from shgrid.core.cubemap import FACES
    from shgrid.io import exr

    for name, face in zip(FACES, faces):
        exr.write_rgb(pattern.replace("{face}", name), face)


def assert_one_line(err, path):
    """A ShgridError raised by pytest.raises is one line that starts with the file's path."""
    msg = str(err.value)
    assert "\n" not in msg and "\r" not in msg, msg
    assert msg.startswith(str(path)), msg


def mutated_bytes(sources, header: int, overwrite: int):
    """A hypothesis strategy: (name, bytes) of a file from ``sources`` truncated, with bytes flipped
    (anywhere, or in its first ``header`` bytes, where readers trust the file), overwritten (up to
    ``overwrite`` bytes) or inserted."""
    from hypothesis import strategies as st

    @st.composite
    def strategy(draw):
        name = draw(st.sampled_from(sorted(sources)))
        b = bytearray(sources[name])
        for _ in range(draw(st.integers(1, 4))):
            op = draw(st.sampled_from(("truncate", "flip", "flip-header", "overwrite", "insert")))
            n = len(b)
            if n == 0:
                break
            if op == "truncate":
                b = b[: draw(st.integers(0, n - 1))]
            elif op == "flip":
                b[draw(st.integers(0, n - 1))] ^= draw(st.integers(1, 255))
            elif op == "flip-header":
                b[draw(st.integers(0, min(n, header) - 1))] ^= draw(st.integers(1, 255))
            elif op == "overwrite":
                i, k = draw(st.integers(0, n - 1)), draw(st.integers(1, overwrite))
                b[i:i + k] = draw(st.binary(min_size=k, max_size=k))
            else:
                i = draw(st.integers(0, n))
                b[i:i] = draw(st.binary(min_size=1, max_size=16))
        return name, bytes(b)

    return strategy()


# A corner under a lamp and a sky: a floor, a wall and a lamp facing down (its back a back face),
# light of every kind the bake samples (emitter and sky by MIS, the final gather, bounces); add a [grid].
# A rectangular lamp of radiance 2 facing down, 0.9 above the origin (SQUARE_LAMP; closed form in
# tests/test_bake_capture.py), and a grey slab 0.45 below it that hides part of it from the origin
# (a penumbra there). No [grid]: the tests add theirs.
SQUARE_LAMP = """
[[material]]
name = "lamp"
albedo = [0, 0, 0]
emission = [2, 2, 2]
[[object]]
shape = "quad"
corner = [-0.4, 0.9, 0.6]
edge1 = [0, 0, -1.1]
edge2 = [1.1, 0, 0]
material = "lamp"
"""
SLAB = """
[[material]]
name = "slab"
albedo = [0.5, 0.5, 0.5]
[[object]]
shape = "quad"
corner = [0.1, 0.45, 0.5]
edge1 = [0.8, 0, 0]
edge2 = [0, 0, -1.0]
material = "slab"
"""

LAMP_CORNER = """
[[material]]
name = "floor"
albedo = [0.7, 0.6, 0.5]
[[material]]
name = "wall"
albedo = [0.3, 0.6, 0.4]
[[material]]
name = "lamp"
albedo = [0.5, 0.5, 0.5]
emission = [6, 5, 4]
[[object]]
shape = "quad"
corner = [-1.3, 0, 1.2]
edge1 = [2.5, 0, 0]
edge2 = [0, 0, -2.4]
material = "floor"
[[object]]
shape = "quad"
corner = [-0.6, 0, -1.2]
edge1 = [0, 1.4, 0]
edge2 = [0, 0, 2.4]
material = "wall"
[[object]]
shape = "quad"
corner = [-0.2, 1.1, 0.3]
edge1 = [0.5, 0, 0]
edge2 = [0, 0, -0.6]
material = "lamp"
[sky]
radiance = [0.3, 0.4, 0.5]
"""
