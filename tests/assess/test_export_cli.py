"""``bctscan export``: every format read back by an independent reader."""

from __future__ import annotations

import io
import sys

import numpy as np
import pytest
import trimesh

from bctscan.cli import main
from bctscan.errors import MissingExtraError
from bctscan.report import ENCAPSULATED_STL_SOP_CLASS, export_mesh
from tests.fixtures_assess import torso_mesh


@pytest.fixture(scope="module")
def mesh(tmp_path_factory):
    v, f, _ = torso_mesh(41, 40, front_only=True)
    p = tmp_path_factory.mktemp("m") / "scan.ply"
    export_mesh(p, v, f)
    return p, v, f


@pytest.mark.parametrize("suffix", [".ply", ".stl", ".obj"])
@pytest.mark.parametrize("y_up", [False, True])
def test_mesh_formats_read_back(mesh, tmp_path, capsys, suffix, y_up):
    src, v, f = mesh
    out = tmp_path / f"out{suffix}"
    assert main(["export", str(src), "-o", str(out)] + (["--y-up"] if y_up else [])) == 0
    assert str(out) in capsys.readouterr().out
    m = trimesh.load(str(out), process=False)
    want = v * ([1, -1, -1] if y_up else [1, 1, 1])
    if suffix == ".stl":
        assert len(m.faces) == len(f)
        np.testing.assert_allclose(m.triangles, want[f], atol=1e-3)
    else:
        assert len(m.vertices) == len(v) and len(m.faces) == len(f)
        np.testing.assert_allclose(m.vertices, want, atol=1e-4)
    # y-up is a rotation: the outward normals keep pointing to the cameras' side (-z / +z)
    normal_z = np.asarray(m.face_normals)[:, 2].mean()
    assert (normal_z > 0) if y_up else (normal_z < 0)


def test_dicom_encapsulated_stl(mesh, tmp_path, capsys):
    pydicom = pytest.importorskip("pydicom")
    src, v, f = mesh
    out = tmp_path / "scan.dcm"
    assert main(["export", str(src), "-o", str(out), "--patient-id", "BCT-0042"]) == 0
    ds = pydicom.dcmread(str(out))
    assert ds.SOPClassUID == ENCAPSULATED_STL_SOP_CLASS == ds.file_meta.MediaStorageSOPClassUID
    assert ds.PatientID == "BCT-0042" and str(ds.PatientName) == "" and ds.PatientBirthDate == ""
    assert ds.Modality == "M3D" and ds.MIMETypeOfEncapsulatedDocument == "model/stl"
    assert ds.MeasurementUnitsCodeSequence[0].CodeValue == "mm"
    stl = bytes(ds.EncapsulatedDocument)[: int(ds.EncapsulatedDocumentLength)]
    m = trimesh.load(io.BytesIO(stl), file_type="stl", process=False)
    assert len(m.faces) == len(f)
    np.testing.assert_allclose(m.triangles, v[f], atol=1e-3)
    # no other identity anywhere in the file
    for kw in (
        "PatientName",
        "OtherPatientIDs",
        "PatientAddress",
        "InstitutionName",
        "OperatorsName",
    ):
        assert not str(getattr(ds, kw, "")).strip()


def test_dicom_needs_patient_id_and_pydicom(mesh, tmp_path, capsys, monkeypatch):
    src, v, f = mesh
    out = tmp_path / "scan.dcm"
    assert main(["export", str(src), "-o", str(out)]) != 0
    assert "--patient-id" in capsys.readouterr().err and not out.exists()
    monkeypatch.setitem(sys.modules, "pydicom", None)
    assert main(["export", str(src), "-o", str(out), "--patient-id", "BCT-1"]) != 0
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "bctscan[dicom]" in err and not out.exists()
    with pytest.raises(MissingExtraError):
        export_mesh(out, v, f, patient_id="BCT-1")


def test_bad_suffix_and_missing_mesh(mesh, tmp_path, capsys):
    src, _, _ = mesh
    assert main(["export", str(src), "-o", str(tmp_path / "x.xyz")]) != 0
    assert ".dcm" in capsys.readouterr().err
    assert main(["export", str(tmp_path / "none.ply"), "-o", str(tmp_path / "x.ply")]) != 0
    assert "does not exist" in capsys.readouterr().err


def test_dicom_refuses_an_unusable_patient_id(mesh, tmp_path, capsys):
    pytest.importorskip("pydicom")
    src, _, _ = mesh
    for bad in ("A\\B", "x" * 65):
        assert main(["export", str(src), "-o", str(tmp_path / "s.dcm"), "--patient-id", bad]) != 0
        assert "patient ID" in capsys.readouterr().err and not (tmp_path / "s.dcm").exists()


def test_export_reports_as_json(mesh, tmp_path, capsys):
    import json

    src, v, f = mesh
    out = tmp_path / "out.stl"
    assert main(["export", str(src), "-o", str(out), "--y-up", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc == {
        "output": str(out),
        "format": "stl",
        "vertices": len(v),
        "triangles": len(f),
        "units": "mm",
        "y_up": True,
    }
