"""The notebook API (``from bctscan import reconstruct, calibrate, assess, Study``): the README's
example runs exactly as written on a virtual capture, and ``import bctscan`` stays light."""

from __future__ import annotations

import ast
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from bctscan.errors import InputError

REPO = Path(__file__).resolve().parents[1]
PUBLIC = {"reconstruct", "calibrate", "assess", "Study"}


def readme_example() -> str:
    """The one Python block of the README's "Python API" section."""
    text = (REPO / "README.md").read_text(encoding="utf-8")
    assert "\n## Python API\n" in text, "README.md has no 'Python API' section"
    section = text.split("\n## Python API\n", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    assert len(blocks) == 1, f"expected one python block in 'Python API', found {len(blocks)}"
    return blocks[0]


def test_import_bctscan_loads_nothing_heavy():
    code = (
        "import sys, bctscan\n"
        "heavy = ('numpy', 'cv2', 'scipy', 'trimesh', 'sqlalchemy', 'bctscan.recon',"
        " 'bctscan.calib', 'bctscan.assess', 'bctscan.store', 'bctscan._api')\n"
        "print(sorted(m for m in heavy if m in sys.modules))\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert res.stdout.strip() == "[]"


def test_the_public_names_are_the_library_s_own():
    import bctscan
    import bctscan.assess
    import bctscan.calib
    import bctscan.store
    from bctscan import Study, assess, calibrate, reconstruct

    assert assess is bctscan.assess
    assert Study is bctscan.store.Study
    assert callable(reconstruct) and callable(calibrate)
    assert set(bctscan.__all__) >= PUBLIC and set(dir(bctscan)) >= PUBLIC
    with pytest.raises(AttributeError, match="no attribute 'reconstruction'"):
        _ = bctscan.reconstruction


def test_the_readme_example_uses_the_public_names_only():
    tree = ast.parse(readme_example())
    imports = [n for n in ast.walk(tree) if isinstance(n, ast.Import | ast.ImportFrom)]
    assert len(imports) == 1 and isinstance(imports[0], ast.ImportFrom)
    assert imports[0].module == "bctscan"
    assert {a.name for a in imports[0].names} == PUBLIC
    assert len([ln for ln in readme_example().splitlines() if ln.strip()]) <= 12


def test_reconstruct_and_calibrate_refuse_what_does_not_go_together(tmp_path):
    from bctscan import calibrate, reconstruct

    with pytest.raises(InputError, match="calibration"):
        reconstruct(tmp_path / "l.jpg", tmp_path / "r.jpg")
    with pytest.raises(InputError, match="not a capture folder"):
        reconstruct(tmp_path / "l.jpg", calibration=tmp_path / "c.json")
    with pytest.raises(InputError, match="capture.json is missing"):
        reconstruct(tmp_path, calibration=tmp_path / "c.json")
    with pytest.raises(InputError, match="matches no files"):
        calibrate(str(tmp_path / "left_*.jpg"), str(tmp_path / "right_*.jpg"), "9x6", 30.0)
    (tmp_path / "left_1.jpg").write_bytes(b"")
    (tmp_path / "right_1.jpg").write_bytes(b"")
    with pytest.raises(InputError, match="COLSxROWS"):
        calibrate(str(tmp_path / "left_*.jpg"), str(tmp_path / "right_*.jpg"), "nine by six", 30.0)
    with pytest.raises(InputError, match="square_mm"):
        calibrate(str(tmp_path / "left_*.jpg"), str(tmp_path / "right_*.jpg"), "9x6")


@pytest.mark.slow
def test_the_readme_example_runs_as_written(sim_small, tmp_path, monkeypatch, capsys):
    """Files -> mesh -> numbers, then a study capture -> mesh, on the half-size virtual capture
    (its chessboard views are ``scan/calib/``, 9x6 inner corners of 30 mm)."""
    import trimesh

    from bctscan import Study
    from tests.fixtures_calib import calibrate_capture

    shutil.copytree(sim_small, tmp_path / "scan")
    with Study.create(tmp_path / "study") as study:
        study.add_operator("admin", "the admin's password", "admin")
        study.login("admin", "the admin's password")
        study.add_operator("nurse", "her password", "nurse")
        visit = study.add_visit(study.find_or_create_patient("BCT-0042"), "post-op")
        cal = study.add_calibration(calibrate_capture(sim_small))
        study.add_capture(visit, folder=sim_small, calibration=cal)
    monkeypatch.chdir(tmp_path)

    namespace: dict = {}
    exec(compile(readme_example(), str(REPO / "README.md"), "exec"), namespace)

    out = capsys.readouterr().out
    volumes = re.search(r"breast volume \(ml\)\s+([\d.]+)\s+([\d.]+)", out)
    assert volumes, out  # mesh -> numbers: both breasts' volumes printed
    assert all(50.0 < float(v) < 2000.0 for v in volumes.groups()), out
    first = trimesh.load(tmp_path / "torso.ply", process=False)
    assert len(first.vertices) > 10_000
    from_study = namespace["mesh"]
    # the same views calibrated by the same code: the study's capture gives the same surface
    assert from_study.n_points == len(first.vertices)
    assert from_study.qa["verdict"] == "good", from_study.qa["verdict_reasons"]
