"""Running code on the real libgphoto2 stack with its virtual camera, in a fresh interpreter.

libgphoto2's virtual USB camera appears only when ``VCAMERADIR`` is set before gphoto2 is
first imported, so each test runs its code in a subprocess; the subprocess can import
:mod:`gp_fault_wrapper` (this folder is on its path) to inject libgphoto2's errors.
"""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import cv2
import numpy as np
import pytest

HERE = Path(__file__).resolve().parent


def _run_gphoto(vcam_dir, code: str, *, timeout: float = 120, check: bool = True) -> dict:
    """Run ``code`` with ``VCAMERADIR=vcam_dir`` (None: no virtual camera).

    Its last stdout line is returned, as JSON.
    """
    env = dict(os.environ)
    env.pop("VCAMERADIR", None)
    if vcam_dir is not None:
        env["VCAMERADIR"] = str(vcam_dir)
    env["PYTHONPATH"] = os.pathsep.join([str(HERE), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    if code.startswith(PRELUDE):  # the prelude, then the test's own (indented) code
        code = PRELUDE + textwrap.dedent(code[len(PRELUDE) :])
    res = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        env=env,
        capture_output=True,
        check=False,
        text=True,
        timeout=timeout,
    )
    if check:
        assert res.returncode == 0, res.stderr
    lines = res.stdout.strip().splitlines()
    assert lines, f"no output; stderr: {res.stderr}"
    return json.loads(lines[-1])


@pytest.fixture
def vcam(tmp_path):
    """A folder of two distinct JPEGs the virtual camera hands out (one per capture, in turn)."""
    d = tmp_path / "vcam"
    d.mkdir()
    for i, value in enumerate((60, 200)):
        img = np.full((120, 160, 3), value, np.uint8)
        img[:, ::8] = 255 - value
        cv2.imwrite(str(d / f"shot{i}.jpg"), img)
    return d


#: Code the stereo tests' subprocesses start with: a rig of two connections to the virtual
#: camera, one reporting serial VC-LEFT and the other VC-RIGHT, each wrapped in a FaultyCamera.
PRELUDE = """
import glob, hashlib, json, os, sys, time
import gphoto2 as gp
from gp_fault_wrapper import FaultyCamera
from bctscan.errors import BctscanError
from bctscan.rig import CameraSpec, NullProjector, Rig, RigProfile
from bctscan.rig import GPhoto2Camera
from bctscan.rig._capture import capture_to_folder

def profile(**kw):
    return RigProfile(kind="gphoto2", name="test", left=CameraSpec(serial="VC-LEFT"),
                      right=CameraSpec(serial="VC-RIGHT"), side=None, **kw)

def pair(left_faults=None, right_faults=None, right_battery=None, prof=None, delay_s=0.0):
    lw = FaultyCamera(gp.Camera(), left_faults, serial="VC-LEFT")
    rw = FaultyCamera(gp.Camera(), right_faults, serial="VC-RIGHT", battery=right_battery,
                      delay_s=delay_s)
    rig = Rig(prof or profile(), GPhoto2Camera(name="left", device=lw),
              GPhoto2Camera(name="right", device=rw), NullProjector())
    return rig, lw, rw

def shoot(rig, dest, **kw):
    try:
        res = capture_to_folder(rig, dest, **kw)
        return {"ok": True, "folder": str(res.folder.path), "qa": res.qa(),
                "warnings": res.warnings}
    except BctscanError as exc:
        return {"ok": False, "error": str(exc), "type": type(exc).__name__,
                "exit_code": exc.exit_code, "kind": getattr(exc, "kind", None)}

def listing(parent):
    return sorted(os.listdir(parent)) if os.path.isdir(parent) else []

def out(**kw):
    print(json.dumps(kw, default=str))
"""


@pytest.fixture
def gp_prelude():
    return PRELUDE


@pytest.fixture
def run_gphoto():
    """``run_gphoto(vcam_dir, code)``: run code on the real stack in a fresh interpreter.

    See :func:`_run_gphoto`.
    """
    return _run_gphoto
