"""Hardened inputs: bad input to every command is refused in one line, never damaged output.

Each case of the battery runs one command on one bad input and checks what a user sees and what
is left on disk: exit code 2, exactly one non-empty line on stderr (``shgrid: error: ...``) that
names the problem (a regex per case), no traceback, and every file under the test's folder
byte-identical afterwards: nothing new (no partial or temporary files), nothing removed, and the
previous output, where the case creates one first, untouched. The command runs in its output
folder, so a file written to the working directory counts as new too.

Most cases run in-process (``cli.main``, captured at the file-descriptor level, where the OpenEXR
library prints); a few go through a real ``python -m shgrid.cli`` to show that no traceback
reaches a terminal. The fuzzing half (bottom) feeds the scene and EXR readers random documents
and mutated files under hypothesis, for a bounded time: they may succeed or raise ShgridError,
nothing else.
"""

import contextlib
import errno
import io
import json
import math
import os
import re
import signal
import stat
import struct
import subprocess
import sys
import tempfile
import tracemalloc
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from shgrid import cli
from shgrid.io import exr
from shgrid.core.errors import ShgridError
from shgrid.scene import FRAME_LINE, load_scene
from shgrid.volume.volume import ProbeVolume

from conftest import DATA, SCENES, child_env, file_size_limit, mutated_bytes

# Where readers trust the file (attributes, sizes, offsets of an EXR or npz header) and how much
# one mutation overwrites.
HEADER_BYTES = 512
OVERWRITE_BYTES = 64

FACE = DATA / "cbox_probe_mitsuba" / "px.exr"  # a real 48 KB OpenEXR file (one cube face, Mitsuba 3)
FACES = str(DATA / "cbox_probe_mitsuba" / "{face}.exr")
PLAIN_EXR = DATA / "openexr-images" / "OrientationCube.exr"  # a cube map, not a volume
FURNACE = (SCENES / "furnace.toml").read_text()
PREVIOUS = b"the previous output: must come through byte-identical\n"
HUGE_DIMS_PEAK_BYTES = 64 << 20  # a refused 10^15-probe grid may not have allocated more than this
NAN_OBJ = "v 0 0 0\nv 1 0 0\nv nan 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\n"
OBJ = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"


# --- inputs ---------------------------------------------------------------------------------


def _exr_bytes(write, array) -> bytes:
    """The bytes of an OpenEXR file written by ``write(path, array)`` (exr.write_cubemap, ...)."""
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "x.exr")
        write(path, array)
        return Path(path).read_bytes()


def _npy_bytes(array) -> bytes:
    buf = io.BytesIO()
    np.save(buf, array)
    return buf.getvalue()


def _volume(layers=False) -> ProbeVolume:
    """A 3 x 2 x 2 volume; with ``layers`` also its indirect. and (2 x 2 texel) visibility. layers."""
    rng = np.random.default_rng(8)
    coeffs = rng.normal(0.0, 0.1, (2, 2, 3, 9, 3))
    coeffs[..., 0, :] += 2.0
    extra = dict(indirect=coeffs / 2, visibility=rng.uniform(0.1, 1.0, (2, 2, 3, 4, 2))) if layers else {}
    return ProbeVolume(coeffs, (0, 0, 0), (2, 1, 1), validity=np.ones((2, 2, 3)), **extra)


def _nan_volume_exr(inp) -> bytes:
    """vol.exr with one NaN coefficient: a well-formed file whose data is damaged."""
    channels, header = exr.read_channels(inp / "vol.exr")
    channels["L00.R"] = channels["L00.R"].copy()
    channels["L00.R"][1, 2] = np.nan
    with tempfile.TemporaryDirectory() as d:
        exr.write_channels(os.path.join(d, "nan.exr"), channels, {k: v for k, v in header.items() if k.startswith("shgrid_")})
        return Path(d, "nan.exr").read_bytes()


def _base_inputs(folder: Path) -> None:
    """The good files every case starts from (its in/ folder); cases add or replace some."""
    vol = _volume()
    vol.save(folder / "vol.exr")
    vol.save(folder / "vol.npz")
    np.save(folder / "pts.npy", np.array([[0.5, 0.5, 0.5, 0, 1, 0], [1.5, 0.2, 0.8, 1, 0, 0]]))
    c = np.zeros((9, 3), np.float32)
    c[0] = 1.0
    np.save(folder / "coeffs.npy", c)
    np.save(folder / "normals.npy", np.eye(3, dtype=np.float32))
    np.savez(folder / "probes.npz", coeffs=np.stack([c, 2 * c]),
             inputs=np.array(["probe_0_0_0.exr", "probe_1_0_0.exr"]))
    (folder / "mesh.obj").write_text(OBJ)
    (folder / "furnace.toml").write_text(FURNACE)


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    folder = tmp_path_factory.mktemp("base")
    _base_inputs(folder)
    return folder


def _source(inp: Path, name) -> bytes:
    p = inp / name
    return p.read_bytes() if p.exists() else Path(name).read_bytes()


def cut(name, fraction):
    """The first ``fraction`` of a base input or a real file: a truncated copy."""
    return lambda inp: (lambda b: b[: int(len(b) * fraction)])(_source(inp, name))


def flip(name, start, count):
    """A copy with ``count`` bytes from ``start`` inverted (negative start: from the end)."""
    def make(inp):
        b = bytearray(_source(inp, name))
        s = start % len(b)
        b[s: s + count] = bytes(x ^ 0xFF for x in b[s: s + count])
        return bytes(b)
    return make


def toml(text):
    """A scene: the furnace with ``text`` replacing or appended (``old => new`` edits, ``+`` appends)."""
    def make(inp):
        s = FURNACE
        for edit in text.split("\n||\n"):
            if edit.startswith("+"):
                s += edit[1:]
            else:
                old, new = edit.split(" => ")
                assert old in s, old
                s = s.replace(old, new, 1)
        return s
    return make


GARBAGE = np.random.default_rng(1).integers(0, 256, 4096, dtype=np.uint8).tobytes()


def _nan_cube(inp):
    cube = np.ones((6, 4, 4, 3), np.float32)
    cube[2, 1, 3, 0] = np.nan
    return _exr_bytes(exr.write_cubemap, cube)


def _inf_latlong(inp):
    ll = np.ones((8, 16, 3), np.float32)
    ll[3, 5, 1] = np.inf
    return _exr_bytes(exr.write_latlong, ll)


# --- the battery ----------------------------------------------------------------------------


@dataclass
class Case:
    """One bad input: ``argv`` (split on spaces; {in}, {out}, {data}, {faces} replaced), the regex
    its one error line must match, extra or replaced inputs, outputs present before the run."""

    argv: str
    pattern: str
    files: dict = field(default_factory=dict)  # name in in/ -> bytes, str or callable(in_folder)
    previous: tuple = ()  # files in out/ created (PREVIOUS) before the run
    readonly: str = ""  # a folder in out/ made read-only (0o555) before the run
    huge: bool = False  # also check that nothing big was allocated

    @property
    def command(self):
        return self.argv.split()[0]


ALREADY = r"{}: already exists; pass --force to replace it"
HUGE = r"1,000,000,000,000,000 probes \(about [\d,]+ GiB for the volume alone\), more than 67,108,864; use fewer probes"

CASES = {
    # project: cube-map and lat-long EXRs -> coefficients
    "project-truncated-exr": Case("project {in}/cut.exr -o {out}/c.npy",
                                  r"cut\.exr: cannot read OpenEXR file .*damaged or truncated",
                                  {"cut.exr": cut(FACE, 0.5)}),
    "project-garbage-exr": Case("project {in}/junk.exr -o {out}/c.npy",
                                r"junk\.exr: not an OpenEXR file \(bad magic number\)", {"junk.exr": GARBAGE}),
    "project-empty-exr": Case("project {in}/empty.exr -o {out}/c.npy", r"empty\.exr: not an OpenEXR file \(empty file\)",
                              {"empty.exr": b""}),
    "project-flipped-header": Case("project {in}/flip.exr -o {out}/c.npy",
                                   r"flip\.exr: cannot read OpenEXR file .*damaged", {"flip.exr": flip(FACE, 8, 48)}),
    "project-nan-texel": Case("project {in}/nan.exr -o {out}/c.npy",
                              r"nan\.exr: .*NaN.*face py row 1 column 3.*--nonfinite zero", {"nan.exr": _nan_cube}),
    "project-inf-texel": Case("project {in}/inf.exr -o {out}/c.npy", r"inf\.exr: .*Inf.*row 3 column 5.*--nonfinite zero",
                              {"inf.exr": _inf_latlong}),
    "project-missing-face": Case("project {in}/{face}.exr -o {out}/c.npy",
                                 r"missing face file\(s\) .*nz\.exr; the pattern must name six files",
                                 {f"{f}.exr": (DATA / "cbox_probe_mitsuba" / f"{f}.exr").read_bytes()
                                  for f in ("px", "nx", "py", "ny", "pz")}),
    "project-missing-folder": Case("project {faces} -o {out}/nodir/c.npy", r"output folder .*nodir does not exist"),
    "project-folder-is-a-file": Case("project {faces} -o {in}/mesh.obj/c.npy", r"mesh\.obj is a file, not a folder"),
    "project-read-only-folder": Case("project {faces} -o {out}/ro/c.npy", r"output folder .*ro is not writable",
                                     readonly="ro"),
    "project-output-exists": Case("project {faces} --face-convention opengl -o {out}/c.npy",
                                  ALREADY.format(r"c\.npy"), previous=("c.npy",)),
    "project-force-damaged-input": Case("project {in}/cut.exr -o {out}/c.npy --force", r"cut\.exr: cannot read OpenEXR",
                                        {"cut.exr": cut(FACE, 0.3)}, previous=("c.npy",)),
    "project-unknown-suffix": Case("project {faces} -o {out}/c.txt", r"unknown output type '\.txt'"),
    # irradiance: coefficients and normals
    "irradiance-wrong-shape": Case("irradiance {in}/bad.npy {in}/normals.npy -o {out}/e.npy",
                                   r"bad\.npy: coefficients have shape \(9, 4\)",
                                   {"bad.npy": _npy_bytes(np.zeros((9, 4), np.float32))}),
    "irradiance-truncated-npy": Case("irradiance {in}/coeffs.npy {in}/n.npy -o {out}/e.npy",
                                     r"n\.npy: not a readable NumPy \.npy file", {"n.npy": cut("normals.npy", 0.7)}),
    "irradiance-nan-coefficient": Case("irradiance {in}/nan.npy {in}/normals.npy -o {out}/e.npy",
                                       r"nan\.npy: coefficient \(4, 1\) is not finite",
                                       {"nan.npy": _npy_bytes(np.where(np.arange(27).reshape(9, 3) == 13, np.nan, 1.0))}),
    "irradiance-output-exists": Case("irradiance {in}/coeffs.npy {in}/normals.npy -o {out}/e.csv",
                                     ALREADY.format(r"e\.csv"), previous=("e.csv",)),
    # info: volumes
    "info-truncated-exr": Case("info {in}/cut.exr", r"cut\.exr: cannot read OpenEXR file .*truncated",
                               {"cut.exr": cut("vol.exr", 0.6)}),
    "info-not-a-volume": Case(f"info {PLAIN_EXR}", r"OrientationCube\.exr: header attribute shgrid_version is missing"),
    "info-nan-coefficient": Case("info {in}/nan.exr", r"nan\.exr: 1 non-finite coefficients value",
                                 {"nan.exr": _nan_volume_exr}),
    "info-truncated-npz": Case("info {in}/cut.npz", r"cut\.npz: .*(damaged|not a readable)",
                               {"cut.npz": cut("vol.npz", 0.5)}),
    "info-flipped-npz": Case("info {in}/flip.npz", r"flip\.npz: .*(damaged|not a readable)",
                             {"flip.npz": flip("vol.npz", 200, 16)}),
    "info-text-as-exr": Case("info {in}/notes.exr", r"notes\.exr: not an OpenEXR file", {"notes.exr": "a text file\n"}),
    "info-missing-file": Case("info {in}/gone.exr", r"gone\.exr: no such file"),
    # query: volume + points
    "query-points-wrong-shape": Case("query {in}/vol.exr {in}/p.npy -o {out}/e.npy",
                                     r"p\.npy: points have shape \(4, 5\) .*expected \(N, 6\)",
                                     {"p.npy": _npy_bytes(np.zeros((4, 5)))}),
    "query-points-1d": Case("query {in}/vol.exr {in}/p.npy -o {out}/e.npy", r"p\.npy: points have shape \(6,\)",
                            {"p.npy": _npy_bytes(np.zeros(6))}),
    "query-points-csv-header": Case("query {in}/vol.exr {in}/p.csv -o {out}/e.npy",
                                    r"p\.csv: CSV header is 'x,y,z,a,b,c', expected 'px,py,pz,nx,ny,nz'",
                                    {"p.csv": "x,y,z,a,b,c\n0,0,0,0,1,0\n"}),
    "query-points-csv-text": Case("query {in}/vol.exr {in}/p.csv -o {out}/e.npy", r"p\.csv: not a table of numbers",
                                  {"p.csv": "px,py,pz,nx,ny,nz\n0,0,zero,0,1,0\n"}),
    "query-points-nan": Case("query {in}/vol.exr {in}/p.npy -o {out}/e.npy", r"position at row 1 is not finite",
                             {"p.npy": _npy_bytes(np.array([[0, 0, 0, 0, 1, 0], [np.nan, 0, 0, 0, 1, 0.0]]))}),
    "query-truncated-volume": Case("query {in}/cut.exr {in}/pts.npy -o {out}/e.npy", r"cut\.exr: cannot read OpenEXR",
                                   {"cut.exr": cut("vol.exr", 0.9)}),
    "query-output-exists": Case("query {in}/vol.exr {in}/pts.npy -o {out}/e.npy", ALREADY.format(r"e\.npy"),
                                previous=("e.npy",)),
    "query-bad-scene": Case("query {in}/vol.exr {in}/pts.npy -o {out}/e.npy --leak trace --scene {in}/bad.toml",
                            r"bad\.toml: is not valid TOML", {"bad.toml": toml("+\n[grid\n")}),
    # shade: volume + mesh
    "shade-missing-mesh": Case("shade {in}/vol.exr {in}/gone.obj -o {out}/s.vtp", r"gone\.obj: no such file"),
    "shade-nan-vertex": Case("shade {in}/vol.exr {in}/nan.obj -o {out}/s.vtp",
                             r"nan\.obj: the mesh has non-finite \(NaN/Inf\) vertex positions; fix or re-export",
                             {"nan.obj": NAN_OBJ}),
    "shade-garbage-mesh": Case("shade {in}/vol.exr {in}/junk.ply -o {out}/s.vtp",
                               r"junk\.ply: (cannot read the mesh|the mesh is empty)",
                               {"junk.ply": GARBAGE}),
    "shade-output-exists": Case("shade {in}/vol.exr {in}/mesh.obj -o {out}/s.ply", ALREADY.format(r"s\.ply"),
                                previous=("s.ply",)),
    "shade-missing-folder": Case("shade {in}/vol.exr {in}/mesh.obj -o {out}/nodir/s.vtp", r"nodir does not exist"),
    # assemble: coefficients over a grid
    "assemble-zero-dims": Case("assemble {in}/probes.npz --min 0 0 0 --max 1 1 1 --dims 0 1 1 -o {out}/v.exr",
                               r"--min/--max/--dims: grid dims must be three positive integers, got \(0, 1, 1\)"),
    "assemble-negative-dims": Case("assemble {in}/probes.npz --min 0 0 0 --max 1 1 1 --dims 2 -1 1 -o {out}/v.exr",
                                   r"grid dims must be three positive integers, got \(2, -1, 1\)"),
    "assemble-empty-box": Case("assemble {in}/probes.npz --min 0 0 0 --max 0 1 1 --dims 2 1 1 -o {out}/v.exr",
                               r"grid is flat along x \(min = max = 0\.0\) but has 2 probes there"),
    "assemble-huge-dims": Case("assemble {in}/probes.npz --min 0 0 0 --max 1 1 1 --dims 100000 100000 100000 -o {out}/v.exr",
                               r"--min/--max/--dims: grid dims \(100000, 100000, 100000\) make " + HUGE, huge=True),
    "assemble-truncated-npz": Case("assemble {in}/cut.npz --min 0 0 0 --max 1 1 1 --dims 2 1 1 -o {out}/v.exr",
                                   r"cut\.npz: not a readable NumPy \.npz file", {"cut.npz": cut("probes.npz", 0.5)}),
    "assemble-output-exists": Case("assemble {in}/probes.npz --min 0 0 0 --max 1 0 0 --dims 2 1 1 -o {out}/v.exr",
                                   ALREADY.format(r"v\.exr"), previous=("v.exr",)),
    # bake: scene files
    "bake-malformed-toml": Case("bake {in}/s.toml -o {out}/v.exr", r"s\.toml: is not valid TOML.*line \d+",
                                {"s.toml": toml("+\n[grid\nmin = [0, 0, 0]\n")}),
    "bake-truncated-toml": Case("bake {in}/s.toml -o {out}/v.exr", r"s\.toml: is not valid TOML",
                                {"s.toml": lambda inp: FURNACE[: FURNACE.index("albedo = [0.5, 0.5") + 14]}),
    "bake-unknown-key": Case("bake {in}/s.toml -o {out}/v.exr",
                             r'material\[0\]\.albdo is not a key of a material; did you mean "albedo"\?',
                             {"s.toml": toml("albedo = => albdo =")}),
    "bake-wrong-type": Case("bake {in}/s.toml -o {out}/v.exr",
                            r"material\[0\]\.albedo must be three numbers .* got a string 'white'",
                            {"s.toml": toml('albedo = [0.5, 0.5, 0.5] => albedo = "white"')}),
    "bake-dims-wrong-type": Case("bake {in}/s.toml -o {out}/v.exr", r"grid\.dims must be three whole numbers",
                                 {"s.toml": toml('dims = [3, 3, 3] => dims = "big"')}),
    "bake-negative-dims": Case("bake {in}/s.toml -o {out}/v.exr", r"grid\.dims must be at least 1, got -3",
                               {"s.toml": toml("dims = [3, 3, 3] => dims = [-3, 3, 3]")}),
    "bake-zero-dims-option": Case("bake {in}/furnace.toml -o {out}/v.exr --dims 0 0 0",
                                  r"grid dims must be three positive integers, got \(0, 0, 0\)"),
    "bake-empty-box": Case("bake {in}/s.toml -o {out}/v.exr", r"grid is flat along x .* but has 3 probes there",
                           {"s.toml": toml("max = [0.5, 0.5, 0.5] => max = [-0.5, 0.5, 0.5]")}),
    "bake-huge-dims": Case("bake {in}/s.toml -o {out}/v.exr", r"s\.toml: grid dims .* make " + HUGE,
                           {"s.toml": toml("dims = [3, 3, 3] => dims = [100000, 100000, 100000]")}, huge=True),
    "bake-huge-dims-option": Case("bake {in}/furnace.toml -o {out}/v.exr --dims 100000 100000 100000",
                                  HUGE, huge=True),
    "bake-negative-spacing": Case("bake {in}/furnace.toml -o {out}/v.exr --spacing -1",
                                  r"grid spacing must be a positive number of metres, got -1"),
    "bake-zero-face-size": Case("bake {in}/s.toml -o {out}/v.exr", r"bake\.face_size must be from 1 to 4096, got 0",
                                {"s.toml": toml("face_size = 16 => face_size = 0")}),
    "bake-missing-mesh": Case("bake {in}/s.toml -o {out}/v.exr", r'object\[1\]\.mesh "gone\.obj" does not exist',
                              {"s.toml": toml('+\n[[object]]\nmesh = "gone.obj"\nmaterial = "glowing_wall"\n')}),
    "bake-nan-vertices": Case("bake {in}/s.toml -o {out}/v.exr",
                              r'object\[1\]\.mesh "nan\.obj" has 1 non-finite \(NaN/Inf\) vertex',
                              {"s.toml": toml('+\n[[object]]\nmesh = "nan.obj"\nmaterial = "glowing_wall"\n'),
                               "nan.obj": NAN_OBJ}),
    "bake-not-utf8": Case("bake {in}/s.toml -o {out}/v.exr", r"s\.toml: is not UTF-8 text", {"s.toml": GARBAGE}),
    "bake-truncated-envmap": Case("bake {in}/s.toml -o {out}/v.exr", r"sky\.envmap cannot be used: .*cannot read OpenEXR",
                                  {"s.toml": toml('+\n[sky]\nenvmap = "sky.exr"\n'), "sky.exr": cut(FACE, 0.4)}),
    "bake-missing-scene": Case("bake {in}/gone.toml -o {out}/v.exr", r"gone\.toml: no such scene file"),
    "bake-output-exists": Case("bake {in}/furnace.toml -o {out}/v.exr", ALREADY.format(r"v\.exr"), previous=("v.exr",)),
    "bake-missing-folder": Case("bake {in}/furnace.toml -o {out}/nodir/v.exr", r"nodir does not exist"),
    # scene: loading and screenshots
    "scene-malformed-toml": Case("scene {in}/s.toml", r"s\.toml: is not valid TOML", {"s.toml": toml("+\nname = \n")}),
    "scene-truncated-glb": Case("scene {in}/cut.glb", r"cut\.glb: is a truncated GLB file \(header says \d+ bytes, the file has \d+\)",
                                {"cut.glb": cut(SCENES / "level.glb", 0.5)}),
    "scene-screenshot-exists": Case("scene {in}/furnace.toml --screenshot {out}/s.png", ALREADY.format(r"s\.png"),
                                    previous=("s.png",)),
    "scene-screenshot-missing-folder": Case("scene {in}/furnace.toml --screenshot {out}/nodir/s.png",
                                            r"nodir does not exist"),
    # export: volumes to engines
    "export-truncated-volume": Case("export {in}/cut.exr --to unity -o {out}/u.json", r"cut\.exr: cannot read OpenEXR",
                                    {"cut.exr": cut("vol.exr", 0.5)}),
    "export-output-exists": Case("export {in}/vol.exr --to unity -o {out}/u.json", ALREADY.format(r"u\.json"),
                                 previous=("u.json",)),
    "export-sidecar-exists": Case("export {in}/vol.exr --to threejs -o {out}/t.json", ALREADY.format(r"t\.bin"),
                                  previous=("t.bin",)),
    "export-probe-out-of-range": Case("export {in}/vol.exr --to threejs-probe --probe 9 0 0 -o {out}/p.json",
                                      r"probe index i = 9 is out of range"),
    "export-missing-folder": Case("export {in}/vol.exr --to unity -o {out}/nodir/u.json", r"nodir does not exist"),
    # view: pictures of volumes
    "view-truncated-volume": Case("view {in}/cut.exr --screenshot {out}/v.png", r"cut\.exr: cannot read OpenEXR",
                                  {"cut.exr": cut("vol.exr", 0.5)}),
    "view-screenshot-exists": Case("view {in}/vol.exr --screenshot {out}/v.png", ALREADY.format(r"v\.png"),
                                   previous=("v.png",)),
    "view-screenshot-missing-folder": Case("view {in}/vol.exr --screenshot {out}/nodir/v.png", r"nodir does not exist"),
    "view-default-picture-exists": Case("view {in}/vol.exr", ALREADY.format(r"vol_view\.png"),  # no display: to cwd
                                        previous=("vol_view.png",)),
    "view-bad-slice": Case("view {in}/vol.exr --screenshot {out}/v.png --slice-at 2", r"--slice-at 2: give a fraction"),
}

# Through a real interpreter: no traceback reaches the terminal, whatever the library prints.
SUBPROCESS_CASES = ["project-truncated-exr", "info-truncated-npz", "bake-malformed-toml", "shade-nan-vertex",
                    "query-output-exists"]


def _commands() -> set:
    return set(next(a for a in cli.build_parser()._actions if a.dest == "command").choices)


def _require(command: str) -> None:
    assert command in _commands(), f"'shgrid {command}' is not in shgrid/cli/: its refusals cannot be checked"


def test_every_command_that_reads_input_has_cases():
    no_input = {"devices"}
    untested = _commands() - no_input - {case.command for case in CASES.values()}
    assert not untested, f"no bad-input case for: {', '.join(sorted(untested))}"


def _prepare(case: Case, tmp_path: Path, base: Path):
    inp, out = tmp_path / "in", tmp_path / "out"
    inp.mkdir()
    out.mkdir()
    for p in base.iterdir():
        (inp / p.name).write_bytes(p.read_bytes())
    for name, value in case.files.items():
        value = value(inp) if callable(value) else value
        (inp / name).write_bytes(value.encode() if isinstance(value, str) else value)
    for name in case.previous:
        (out / name).write_bytes(PREVIOUS)
    argv = [a.replace("{in}", str(inp)).replace("{out}", str(out)).replace("{faces}", FACES)
            for a in case.argv.split()]
    return inp, out, argv


def _snapshot(folder: Path) -> dict:
    return {str(p.relative_to(folder)): (p.read_bytes() if p.is_file() else None)
            for p in sorted(folder.rglob("*"))}


def assert_refused(code: int, out: str, err: str, pattern: str) -> None:
    assert "Traceback" not in err and "Traceback" not in out, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2, f"exit code {code}, stderr:\n{err}"
    assert len(lines) == 1, f"expected one line on stderr, got:\n{err}"
    assert lines[0].startswith("shgrid: error: "), lines[0]
    assert re.search(pattern, lines[0]), f"{pattern!r} not in {lines[0]!r}"


@pytest.mark.parametrize("name", list(CASES))
def test_bad_input_is_refused_in_one_line(name, tmp_path, base, capfd, monkeypatch):
    case = CASES[name]
    _require(case.command)
    inp, out, argv = _prepare(case, tmp_path, base)
    if case.readonly:
        ro = out / case.readonly
        ro.mkdir()
        ro.chmod(0o555)
        if os.access(ro, os.W_OK):  # root (as in CI containers) writes anywhere: chmod proves nothing
            ro.chmod(0o755)
            pytest.skip("running as root (uid 0): a 0o555 folder is still writable, so it cannot be refused; "
                        "project-folder-is-a-file covers an unwritable output path")
    monkeypatch.chdir(out)  # a file written to the working directory is new too
    for var in ("DISPLAY", "WAYLAND_DISPLAY"):  # shgrid view must not open a window
        monkeypatch.delenv(var, raising=False)
    before = _snapshot(tmp_path)
    if case.huge:
        tracemalloc.start()
    try:
        code = cli.main(argv)
    finally:
        if case.huge:
            peak = tracemalloc.get_traced_memory()[1]
            tracemalloc.stop()
        if case.readonly:
            (out / case.readonly).chmod(0o755)
    captured = capfd.readouterr()
    assert_refused(code, captured.out, captured.err, case.pattern)
    assert _snapshot(tmp_path) == before, "files were added, removed or changed"
    if case.huge:
        assert peak < HUGE_DIMS_PEAK_BYTES, f"{peak / 2**20:.0f} MiB allocated before the grid was refused"


@pytest.mark.parametrize("name", SUBPROCESS_CASES)
def test_bad_input_through_a_real_process(name, tmp_path, base):
    case = CASES[name]
    _require(case.command)
    inp, out, argv = _prepare(case, tmp_path, base)
    before = _snapshot(tmp_path)
    r = subprocess.run([sys.executable, "-m", "shgrid.cli", *argv], cwd=out, env=child_env(drop=("SHGRID_DEBUG",)),
                       capture_output=True, text=True, timeout=120)
    assert_refused(r.returncode, r.stdout, r.stderr, case.pattern)
    assert _snapshot(tmp_path) == before


def test_force_replaces_an_existing_output(tmp_path, capfd):
    out = tmp_path / "e.npy"
    out.write_bytes(PREVIOUS)
    c = np.zeros((9, 3), np.float32)
    np.save(tmp_path / "c.npy", c)
    np.save(tmp_path / "n.npy", np.eye(3))
    argv = ["irradiance", str(tmp_path / "c.npy"), str(tmp_path / "n.npy"), "-o", str(out)]
    assert cli.main(argv) == 2 and out.read_bytes() == PREVIOUS
    assert cli.main(argv + ["--force"]) == 0
    np.testing.assert_array_equal(np.load(out), np.zeros((3, 3), np.float32))
    assert sorted(os.listdir(tmp_path)) == ["c.npy", "e.npy", "n.npy"]
    capfd.readouterr()


def test_every_command_that_writes_takes_force():
    sub = next(a for a in cli.build_parser()._actions if a.dest == "command")
    writers = {"project", "irradiance", "query", "shade", "assemble", "bake", "scene", "export", "view"}
    for command in sorted(writers & set(sub.choices)):
        options = {o for a in sub.choices[command]._actions for o in a.option_strings}
        assert "--force" in options, command


# --- fuzzing: the scene and EXR readers raise ShgridError or succeed, nothing else -----------

# Bounded: each fuzz test takes a few seconds on 2 cores; a reader stuck this long on one input hangs.
FUZZ = settings(max_examples=300, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
HANG_SECONDS = 10
SAMPLE_SCENES = ("cornell_box", "courtyard", "furnace", "level", "two_rooms")


@contextlib.contextmanager
def _no_hang(what: str):
    """Fail (TimeoutError, not ShgridError) if the block runs longer than HANG_SECONDS."""
    def alarm(signum, frame):
        raise TimeoutError(f"{what}: still running after {HANG_SECONDS} s")

    old = signal.signal(signal.SIGALRM, alarm)
    signal.alarm(HANG_SECONDS)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def _only_shgrid_errors(fn, what: str):
    """Run ``fn``: success and ShgridError (one line) pass; any other exception fails the test."""
    with _no_hang(what), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            fn()
        except ShgridError as e:
            assert "\n" not in str(e).strip(), f"{what}: a multi-line message: {e!r}"


@pytest.fixture(scope="module")
def fuzz_dir(tmp_path_factory, base):
    """Files a fuzzed scene may name (good, damaged, missing, a folder) and the sample scenes."""
    d = tmp_path_factory.mktemp("fuzz")
    (d / "mesh.obj").write_text(OBJ)
    (d / "nan.obj").write_text(NAN_OBJ)
    (d / "junk.ply").write_bytes(GARBAGE)
    (d / "level.glb").write_bytes((SCENES / "level.glb").read_bytes())
    (d / "sub").mkdir()
    exr.write_latlong(str(d / "sky.exr"), np.random.default_rng(2).random((8, 16, 3)).astype(np.float32))
    exr.write_cubemap(str(d / "cube.exr"), np.random.default_rng(3).random((6, 4, 4, 3)).astype(np.float32))
    (d / "cut.exr").write_bytes((d / "sky.exr").read_bytes()[:700])
    for name in SAMPLE_SCENES:
        (d / f"{name}.toml").write_text((SCENES / f"{name}.toml").read_text())
    for name in ("vol.exr", "vol.npz"):
        (d / name).write_bytes((base / name).read_bytes())
    _volume().save(d / "volh.exr", half=True)
    _volume(layers=True).save(d / "voll.exr")
    return d


# The scene grammar (CONVENTIONS §7): every table and key, each with values of the right kind and,
# as often, of any kind at all.
_ODD_NUMBERS = (0, -0.0, -1, 1e300, -1e300, 1e-300, 2**63, -(2**63) - 1, 10**30, 100000, math.nan, math.inf, -math.inf)
_NUM = st.one_of(st.integers(-3, 6), st.floats(-10, 10), st.sampled_from(_ODD_NUMBERS))
_WORDS = ("auto", "box", "quad", "sphere", "point", "spot", "directional", "a", "b", "white", "openexr", "opengl",
          "mesh.obj", "nan.obj", "junk.ply", "level.glb", "gone.obj", "sub", "sky.exr", "cube.exr", "cut.exr", "")
_SCALAR = st.one_of(_NUM, st.booleans(), st.sampled_from(_WORDS),
                    st.text(st.characters(codec="utf-8", exclude_categories=("Cs",)), max_size=6))
_ANY = st.recursive(_SCALAR, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                     st.dictionaries(st.sampled_from(("a", "min", "x")), inner, max_size=2)),
                    max_leaves=6)
_VEC3 = st.lists(st.floats(-2, 2), min_size=3, max_size=3)
_COLOR = st.one_of(st.floats(0, 1), st.lists(st.floats(0, 1), min_size=3, max_size=3))
_FILES = st.sampled_from(("mesh.obj", "nan.obj", "junk.ply", "level.glb", "gone.obj", "sub", "cube.exr"))


def _table(required: dict, optional: dict = None):
    return st.fixed_dictionaries(required, optional=optional or {})


_MATERIAL = _table({"albedo": _COLOR}, {"emission": _COLOR})  # named a, b, c in scene_documents
_SHAPES = {
    "box": ({"min": st.just([-1.0, -1.0, -1.0]), "max": _VEC3}, {"inward": st.booleans()}),
    "quad": ({"corner": _VEC3, "edge1": _VEC3, "edge2": _VEC3}, {}),
    "sphere": ({"center": _VEC3, "radius": st.floats(0, 2)}, {"subdivisions": st.integers(-1, 4)}),
    "mesh": ({"mesh": _FILES}, {"flip": st.booleans()}),
}
_PLACEMENT = {"translate": _VEC3, "rotate_deg": _VEC3, "scale": st.one_of(st.floats(-2, 2), _VEC3),
              "name": st.text(max_size=4)}
_LIGHTS = {
    "point": {"position": _VEC3, "intensity": _COLOR},
    "spot": {"position": _VEC3, "direction": _VEC3, "intensity": _COLOR},
    "directional": {"direction": _VEC3, "irradiance": _COLOR},
}


@st.composite
def _object(draw):
    shape = draw(st.sampled_from(sorted(_SHAPES)))
    required, optional = _SHAPES[shape]
    head = {"mesh": draw(required["mesh"])} if shape == "mesh" else {"shape": shape}
    body = draw(_table({k: v for k, v in required.items() if k != "mesh"}, {**optional, **_PLACEMENT}))
    return {**head, **body, "material": draw(st.sampled_from(("a", "b", "c", "whte")))}


@st.composite
def _light(draw):
    kind = draw(st.sampled_from(sorted(_LIGHTS)))
    spot = {"inner_deg": st.floats(-10, 100), "outer_deg": st.floats(-10, 100)} if kind == "spot" else {}
    return {"type": kind, **draw(_table(_LIGHTS[kind], {**spot, "name": st.text(max_size=4)}))}


_SKY = st.one_of(_table({"radiance": _COLOR}, {"intensity": st.floats(-1, 4)}),
                 _table({"envmap": st.sampled_from(("sky.exr", "cube.exr", "cut.exr", "gone.exr", "sub"))},
                        {"intensity": st.floats(-1, 4), "face_convention": st.sampled_from(("openexr", "opengl", "dx"))}))
_DIMS = st.lists(st.one_of(st.integers(1, 4), st.sampled_from((0, -2, 100000))), min_size=3, max_size=3)
_GRID = st.one_of(_table({"min": _VEC3, "max": _VEC3, "dims": _DIMS}), _table({"min": _VEC3, "max": _VEC3},
                                                                              {"spacing": st.floats(-1, 2)}),
                  _table({}, {"dims": _DIMS}), _table({}, {"spacing": st.floats(-1, 2)}))
_BAKE = _table({}, {"face_size": st.integers(-1, 64), "bounces": st.one_of(st.just("auto"), st.integers(-1, 5)),
                    "texel_samples": st.integers(0, 4), "light_samples": st.integers(0, 32),
                    "seed": st.integers(-1, 2**64), "backface_threshold": st.floats(-1, 2),
                    "tolerance": st.floats(-1, 1), "max_bounces": st.integers(0, 9)})
_DOCUMENT = _table({"material": st.lists(_MATERIAL, min_size=1, max_size=3),
                    "object": st.lists(_object(), min_size=1, max_size=3)},
                   {"name": st.text(max_size=8), "sky": _SKY, "light": st.lists(_light(), max_size=2),
                    "grid": _GRID, "bake": _BAKE})


def _tables_in(doc: dict):
    """(parent, key) of every table in a document, the document itself first."""
    out = [(None, doc)]
    for v in doc.values():
        if isinstance(v, dict):
            out.append((doc, v))
        elif isinstance(v, list):
            out += [(doc, t) for t in v if isinstance(t, dict)]
    return out


@st.composite
def scene_documents(draw):
    """A scene document from the grammar with up to three defects: a value of any type, an unknown
    key, a key removed."""
    doc = draw(_DOCUMENT)
    doc["material"] = [{"name": "abc"[i], **m} for i, m in enumerate(doc["material"])]
    for _ in range(draw(st.integers(0, 3))):
        _, table = draw(st.sampled_from(_tables_in(doc)))
        op = draw(st.sampled_from(("value", "value", "unknown", "remove")))
        if op == "unknown":
            table[draw(st.sampled_from(("bogus", "albdo", "dim", "Shape")))] = draw(_ANY)
        elif table:
            key = draw(st.sampled_from(sorted(table)))
            if op == "remove":
                del table[key]
            else:
                table[key] = draw(_ANY)
    return doc


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)  # a TOML basic string for these characters
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return "{" + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + "}"


def to_toml(doc: dict) -> str:
    """TOML text of a document: scalars first, then [tables] and [[arrays of tables]]."""
    def is_tables(v):
        return isinstance(v, list) and v and all(isinstance(x, dict) for x in v)

    lines = [FRAME_LINE]
    lines += [f"{k} = {_toml_value(v)}" for k, v in doc.items() if not isinstance(v, dict) and not is_tables(v)]
    for k, v in doc.items():
        if isinstance(v, dict):
            lines += [f"[{k}]"] + [f"{kk} = {_toml_value(x)}" for kk, x in v.items()]
        elif is_tables(v):
            for t in v:
                lines += [f"[[{k}]]"] + [f"{kk} = {_toml_value(x)}" for kk, x in t.items()]
    return "\n".join(lines) + "\n"


_LITERALS = ("nan", "inf", "-1", "0", "1e400", "-0.0", "100000", "9223372036854775808", '"x"', "[]", "[1, 2]",
             "true", "{}", "[[]]", "'", "[", "=")


@st.composite
def mutated_scene_text(draw):
    """A sample scene's text with one to three edits: numbers replaced, lines dropped or doubled,
    characters inserted or deleted, or cut short."""
    name = draw(st.sampled_from(SAMPLE_SCENES))
    text = (SCENES / f"{name}.toml").read_text()
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(("number", "number", "line", "insert", "delete", "truncate")))
        if op == "number":
            spans = [m.span() for m in re.finditer(r"-?\d+(\.\d+)?(e-?\d+)?|\btrue\b|\bfalse\b|\"[^\"\n]*\"", text)]
            if not spans:  # cut short by an earlier edit
                continue
            a, b = draw(st.sampled_from(spans))
            text = text[:a] + draw(st.one_of(st.sampled_from(_LITERALS), st.integers().map(str))) + text[b:]
        elif op == "line":
            lines = text.split("\n")
            i = draw(st.integers(0, len(lines) - 1))
            lines[i:i + 1] = draw(st.sampled_from(([], [lines[i]] * 2)))
            text = "\n".join(lines)
        elif op == "insert":
            i = draw(st.integers(0, len(text)))
            text = text[:i] + draw(st.text(st.sampled_from('[]{}=".,#\n0123456789-+eainf xyz'), max_size=6)) + text[i:]
        elif op == "delete":
            i = draw(st.integers(0, len(text)))
            text = text[:i] + text[i + draw(st.integers(1, 40)):]
        else:
            text = text[: draw(st.integers(0, len(text)))]
    return name, text




@FUZZ
@given(doc=scene_documents())
def test_fuzz_scene_grammar(doc, fuzz_dir):
    path = fuzz_dir / "g.toml"
    path.write_text(to_toml(doc), encoding="utf-8")
    _only_shgrid_errors(lambda: load_scene(path), f"load_scene on\n{path.read_text()}")


@FUZZ
@given(case=mutated_scene_text())
def test_fuzz_scene_mutations(case, fuzz_dir):
    name, text = case
    path = fuzz_dir / f"m_{name}.toml"
    path.write_text(text, encoding="utf-8")
    _only_shgrid_errors(lambda: load_scene(path), f"load_scene on a mutated {name}.toml:\n{text}")


def _exr_sources(fuzz_dir) -> dict:
    names = ("sky.exr", "cube.exr")
    out = {n: (fuzz_dir / n).read_bytes() for n in names}
    out["mitsuba_pz.exr"] = (DATA / "cbox_probe_mitsuba" / "pz.exr").read_bytes()  # a real renderer's file
    return out


@FUZZ
@given(data=st.data())
def test_fuzz_environment_reader(data, fuzz_dir):
    name, blob = data.draw(mutated_bytes(_exr_sources(fuzz_dir), HEADER_BYTES, OVERWRITE_BYTES))
    path = fuzz_dir / "e.exr"
    path.write_bytes(blob)
    _only_shgrid_errors(lambda: exr.read_environment(path), f"read_environment on a mutated {name}")


@FUZZ
@given(data=st.data())
def test_fuzz_volume_reader(data, fuzz_dir):
    sources = {n: (fuzz_dir / n).read_bytes() for n in ("vol.exr", "vol.npz", "volh.exr", "voll.exr")}
    name, blob = data.draw(mutated_bytes(sources, HEADER_BYTES, OVERWRITE_BYTES))
    path = fuzz_dir / f"v{os.path.splitext(name)[1]}"
    path.write_bytes(blob)
    _only_shgrid_errors(lambda: ProbeVolume.load(path), f"ProbeVolume.load on a mutated {name}")


# --- what the fuzzing found, kept as regression tests ----------------------------------------


def _zip_entry_field(offset: int, value: int):
    """The first central-directory entry of an .npz with the 2-byte field at ``offset`` set."""
    def edit(b: bytearray):
        struct.pack_into("<H", b, b.find(b"PK\x01\x02") + offset, value)
    return edit


def _exr_attribute(name: bytes, edit):
    """Apply ``edit(b, i)`` at the start of attribute ``name``'s type name in an OpenEXR header."""
    def apply(b: bytearray):
        i = b.find(name + b"\x00")
        assert i > 0, name
        edit(b, i + len(name) + 1)
    return apply


def _set_int_value(b, t):  # t: the type name "int"; then a 4-byte size, then the value
    struct.pack_into("<i", b, t + 4 + 4, 1 << 30)


FOUND = {
    # zipfile raises NotImplementedError / RuntimeError, not BadZipFile, for these; np.load passes them on.
    "npz-compression-method": ("vol.npz", _zip_entry_field(10, 99), r"not a readable NumPy \.npz file \(That compression"),
    "npz-zip-version": ("vol.npz", _zip_entry_field(6, 92), r"not a readable NumPy \.npz file \(zip file version 9\.2"),
    "npz-encrypted-flag": ("vol.npz", _zip_entry_field(8, 1), r"not a readable NumPy \.npz file \(.*password required"),
    "npz-truncated": ("vol.npz", lambda b: b.__delitem__(slice(len(b) // 2, None)), r"not a readable NumPy \.npz"),
    "npz-bad-crc": ("vol.npz", lambda b: b.__setitem__(200, b[200] ^ 0xFF), r"Bad CRC-32"),
    # A damaged attribute type name: the bindings return an opaque object whose repr() fails to decode.
    "exr-attribute-type-not-text": ("vol.exr", _exr_attribute(b"shgrid_basis", lambda b, t: b.__setitem__(t + 3, 0xE9)),
                                    r"header attribute shgrid_basis has an unexpected type; the file is damaged"),
    "exr-sh-order-opaque": ("vol.exr", _exr_attribute(b"shgrid_sh_order", lambda b, t: b.__setitem__(t + 2, ord("u"))),
                            r"header attribute shgrid_sh_order has an unexpected type"),
    # Found while reading the loader for the fuzzer: 2^30 squared visibility texels were named one by one.
    "exr-visibility-size-huge": ("voll.exr", _exr_attribute(b"shgrid_visibility_size", _set_int_value),
                                 r"shgrid_visibility_size 1073741824 does not match the file's \d+ channels"),
}


@pytest.mark.parametrize("name", list(FOUND))
def test_fuzz_finds_are_refused(name, fuzz_dir, tmp_path):
    source, edit, pattern = FOUND[name]
    b = bytearray((fuzz_dir / source).read_bytes())
    edit(b)
    path = tmp_path / source
    path.write_bytes(bytes(b))
    with _no_hang(name), pytest.raises(ShgridError, match=pattern):
        ProbeVolume.load(path)


# --- outputs with no room: a full disk, a quota, a file-size limit ---------------------------------

# Every command that writes a file, on the base inputs; {out}/NAME is the file the line must name.
NO_ROOM = {
    "project": ("project {faces} -o {out}/c.npy", "c.npy"),
    "irradiance": ("irradiance {in}/coeffs.npy {in}/normals.npy -o {out}/e.csv", "e.csv"),
    "query": ("query {in}/vol.exr {in}/pts.npy -o {out}/e.npy", "e.npy"),
    "shade": ("shade {in}/vol.exr {in}/mesh.obj -o {out}/s.vtp", "s.vtp"),
    "assemble": ("assemble {in}/probes.npz --min 0 0 0 --max 1 0 0 --dims 2 1 1 -o {out}/v.exr", "v.exr"),
    "export-unity": ("export {in}/vol.exr --to unity -o {out}/u.json", "u.json"),
    "export-threejs": ("export {in}/vol.exr --to threejs -o {out}/t.json", "t.bin"),  # its texels first
    "export-gltf": ("export {in}/vol.exr --to gltf --probe 0 0 0 -o {out}/g.glb", "g.glb"),
    "export-npz": ("export {in}/vol.exr --to npz -o {out}/v.npz", "v.npz"),
}


@pytest.mark.parametrize("name", list(NO_ROOM))
def test_an_output_on_a_full_disk_is_one_line_and_leaves_nothing(name, tmp_path, base, capfd, monkeypatch):
    # ENOSPC when the finished file is flushed, as file systems with delayed allocation (and NFS)
    # report it: the same for every writer, whoever wrote the bytes.
    argv_text, named = NO_ROOM[name]
    _require(argv_text.split()[0])
    inp, out, argv = _prepare(Case(argv_text, ""), tmp_path, base)
    real_fsync = os.fsync

    def fsync(fd):
        if not stat.S_ISDIR(os.fstat(fd).st_mode):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        real_fsync(fd)

    monkeypatch.chdir(out)
    before = _snapshot(tmp_path)
    monkeypatch.setattr(os, "fsync", fsync)
    code = cli.main(argv)
    monkeypatch.setattr(os, "fsync", real_fsync)
    captured = capfd.readouterr()
    assert_refused(code, captured.out, captured.err,
                   rf"^shgrid: error: {re.escape(str(out / named))}: no space left on the device: it needs "
                   rf"(about|more than the) [\d,]+ bytes.* and [\d,]+ bytes.* are free on its file system; free space "
                   rf"in {re.escape(str(out))} \(or write the file elsewhere\), then run the command again$")
    assert _snapshot(tmp_path) == before, "files were added, removed or changed"


def test_a_query_past_the_file_size_limit_is_one_line_and_keeps_the_previous_output(tmp_path, base, capfd):
    rng = np.random.default_rng(11)
    pts = np.concatenate([rng.uniform(0, 1, (4000, 3)), rng.normal(size=(4000, 3))], axis=1)
    np.save(tmp_path / "pts.npy", pts)
    out = tmp_path / "e.npy"
    argv = ["query", str(base / "vol.exr"), str(tmp_path / "pts.npy"), "-o", str(out), "--force"]
    assert cli.main(argv) == 0  # also builds the query kernel: nothing but the output is written below
    previous = out.read_bytes()
    capfd.readouterr()
    with file_size_limit(16384):
        code = cli.main(argv)
    captured = capfd.readouterr()
    assert_refused(code, captured.out, captured.err,
                   rf"^shgrid: error: {re.escape(str(out))}: file too large for this process's file-size limit: it "
                   r"needs about 48,128 bytes \(47\.0 KiB\) and the limit \(ulimit -f\) is 16,384 bytes \(16\.0 KiB\); "
                   r"raise the limit \(ulimit -f unlimited\), then run the command again$")
    assert len(previous) == 48_128  # the bytes named are the output's: 4000 x 3 float32 and the header
    assert out.read_bytes() == previous and sorted(os.listdir(tmp_path)) == ["e.npy", "pts.npy"]
