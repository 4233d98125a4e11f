"""Mesh export: binary PLY, STL, OBJ and DICOM Encapsulated STL.

Files are written atomically (never half a file).

Meshes are in mm. By default they keep the scanner's frame (left camera: x right, y down,
z forward); ``y_up=True`` turns them half a turn about x, ``(x, y, z) -> (x, -y, -z)``, for
tools that expect y up and the subject facing +z (a rotation: the winding and the patient's
sides are unchanged).
"""

from __future__ import annotations

import datetime as _dt
from pathlib import Path

import numpy as np

from bctscan.errors import InputError, MissingExtraError
from bctscan.io import atomic_write_bytes

#: Suffix -> format name.
MESH_FORMATS = {".ply": "ply", ".stl": "stl", ".obj": "obj", ".dcm": "dcm"}

#: SOP Class UID of Encapsulated STL Storage.
ENCAPSULATED_STL_SOP_CLASS = "1.2.840.10008.5.1.4.1.1.104.3"


def to_y_up(vertices) -> np.ndarray:
    """Camera-frame vertices (y down, z forward) turned to y up, subject facing +z.

    Parameters
    ----------
    vertices : (V, 3) array_like, mm
        In the camera frame.

    Returns
    -------
    (V, 3) float64 ndarray, mm
        A copy with y and z negated.
    """
    v = np.array(vertices, dtype=np.float64, copy=True)
    v[:, 1:] *= -1.0
    return v


def _checked(vertices, faces) -> tuple[np.ndarray, np.ndarray]:
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces if faces is not None else np.zeros((0, 3)), dtype=np.int64)
    if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0:
        raise InputError(f"mesh to export needs (V, 3) vertices, got shape {v.shape}")
    if not np.isfinite(v).all():
        raise InputError(
            f"mesh to export has {int((~np.isfinite(v).all(axis=1)).sum())} vertices with NaN/inf"
        )
    if f.ndim != 2 or f.shape[1] != 3:
        raise InputError(f"mesh to export needs (F, 3) faces, got shape {f.shape}")
    if len(f) and (f.min() < 0 or f.max() >= len(v)):
        raise InputError("mesh to export has faces indexing missing vertices")
    return v, f


def mesh_bytes(vertices, faces, fmt: str, *, vertex_colors=None) -> bytes:
    """Encode a triangle mesh (mm) as ``ply`` (binary), ``stl`` (binary) or ``obj`` bytes.

    Parameters
    ----------
    vertices : (V, 3) float, mm
    faces : (F, 3) int or None (PLY and OBJ only: a point cloud)
    fmt : {"ply", "stl", "obj"}
    vertex_colors : (V, 3) or (V, 4) uint8, optional
        PLY only.

    Returns
    -------
    bytes
        The encoded file.
    """
    import trimesh

    fmt = fmt.lower().lstrip(".")
    if fmt not in ("ply", "stl", "obj"):
        raise InputError(f"mesh format {fmt!r} is not one of ply, stl, obj")
    v, f = _checked(vertices, faces)
    if fmt == "stl" and len(f) == 0:
        raise InputError("STL holds triangles only; this mesh has none (export PLY instead)")
    mesh = trimesh.Trimesh(v, f, vertex_colors=vertex_colors, process=False, validate=False)
    if fmt == "ply":
        data = trimesh.exchange.ply.export_ply(mesh, encoding="binary")
    elif fmt == "stl":
        data = trimesh.exchange.stl.export_stl(mesh)
    else:
        data = trimesh.exchange.obj.export_obj(
            mesh,
            include_normals=False,
            include_color=False,
            include_texture=False,
            header="bctscan mesh, mm",
        )
    return data.encode() if isinstance(data, str) else bytes(data)


def dicom_stl_bytes(
    vertices,
    faces,
    *,
    patient_id: str,
    description: str = "Torso surface scan",
    when: _dt.datetime | None = None,
) -> bytes:
    """A DICOM Encapsulated STL object (SOP Class 1.2.840.10008.5.1.4.1.1.104.3) of the mesh.

    The binary STL (mm) is the Encapsulated Document (MIME type ``model/stl``; measurement
    units UCUM ``mm``). The only identity written is ``patient_id`` (the study ID) as
    PatientID; Patient's Name, Birth Date and Sex are present and empty, as the standard
    requires. New Study, Series, SOP Instance and Frame of Reference UIDs each call.

    Parameters
    ----------
    vertices : (V, 3) float, mm
    faces : (F, 3) int
    patient_id : str
        The study ID (1 to 64 characters, no backslash).
    description : str
        Series and document title.
    when : datetime, optional
        Content date and time (default now, UTC).

    Returns
    -------
    bytes
        The DICOM file (Part 10, explicit VR little endian).

    Raises
    ------
    MissingExtraError
        Without pydicom (``bctscan[dicom]``).
    """
    try:
        import pydicom
        from pydicom.dataset import Dataset, FileMetaDataset
        from pydicom.uid import UID, ExplicitVRLittleEndian, generate_uid
    except ImportError:
        raise MissingExtraError("dicom", "DICOM export") from None
    pid = str(patient_id or "").strip()
    if not pid or len(pid) > 64 or "\\" in pid or not pid.isprintable():
        raise InputError(
            f"patient ID {patient_id!r} is not usable in DICOM: give 1 to 64 printable "
            "characters without a backslash (--patient-id)"
        )
    stl = mesh_bytes(vertices, faces, "stl")
    when = when or _dt.datetime.now(_dt.UTC)
    date, time = when.strftime("%Y%m%d"), when.strftime("%H%M%S")

    meta = FileMetaDataset()
    meta.MediaStorageSOPClassUID = UID(ENCAPSULATED_STL_SOP_CLASS)
    sop_uid = generate_uid()
    meta.MediaStorageSOPInstanceUID = sop_uid
    meta.TransferSyntaxUID = ExplicitVRLittleEndian
    ds = Dataset()
    ds.file_meta = meta
    ds.SpecificCharacterSet = "ISO_IR 192"
    ds.SOPClassUID = ENCAPSULATED_STL_SOP_CLASS
    ds.SOPInstanceUID = sop_uid
    # patient: the study ID only
    ds.PatientName = ""
    ds.PatientID = pid
    ds.PatientBirthDate = ""
    ds.PatientSex = ""
    # study, series, equipment
    ds.StudyInstanceUID = generate_uid()
    ds.StudyDate, ds.StudyTime = date, time
    ds.StudyID = ""
    ds.AccessionNumber = ""
    ds.ReferringPhysicianName = ""
    ds.Modality = "M3D"
    ds.SeriesInstanceUID = generate_uid()
    ds.SeriesNumber = 1
    ds.SeriesDescription = description
    ds.FrameOfReferenceUID = generate_uid()
    ds.PositionReferenceIndicator = ""
    ds.Manufacturer = "bctscan"
    ds.ManufacturerModelName = "bctscan stereo structured-light scanner"
    ds.SoftwareVersions = _version()
    # encapsulated document
    ds.InstanceNumber = 1
    ds.ContentDate, ds.ContentTime = date, time
    ds.AcquisitionDateTime = date + time
    ds.BurnedInAnnotation = "NO"
    ds.DocumentTitle = description
    ds.ConceptNameCodeSequence = []
    ds.MIMETypeOfEncapsulatedDocument = "model/stl"
    unit = Dataset()
    unit.CodeValue, unit.CodingSchemeDesignator, unit.CodeMeaning = "mm", "UCUM", "mm"
    ds.MeasurementUnitsCodeSequence = [unit]
    ds.EncapsulatedDocument = stl + (b"\x00" if len(stl) % 2 else b"")
    ds.EncapsulatedDocumentLength = len(stl)

    import io

    buf = io.BytesIO()
    if int(pydicom.__version__.split(".")[0]) >= 3:
        pydicom.dcmwrite(buf, ds, enforce_file_format=True)
    else:  # pydicom 2.4
        pydicom.dcmwrite(buf, ds, write_like_original=False)
    return buf.getvalue()


def _version() -> str:
    from bctscan import __version__

    return str(__version__)


def export_mesh(
    path: str | Path,
    vertices,
    faces,
    *,
    vertex_colors=None,
    y_up: bool = False,
    patient_id: str | None = None,
) -> Path:
    """Write a mesh; the format follows the suffix (.ply binary, .stl binary, .obj, .dcm).

    Atomic: the file appears complete or not at all.

    Parameters
    ----------
    path : path ending in .ply, .stl, .obj or .dcm
    vertices : (V, 3) float, mm, camera frame
    faces : (F, 3) int
    vertex_colors : optional, PLY only
    y_up : bool
        Write y up, subject facing +z (see the module docstring).
    patient_id : str
        The study ID; required for .dcm (DICOM Encapsulated STL), ignored otherwise.

    Returns
    -------
    Path
        The file written.
    """
    path = Path(path)
    fmt = MESH_FORMATS.get(path.suffix.lower())
    if fmt is None:
        raise InputError(f"cannot export {path}: use a .ply, .stl, .obj or .dcm file name")
    v, f = _checked(vertices, faces)
    if y_up:
        v = to_y_up(v)
    if fmt == "dcm":
        if patient_id is None:
            raise InputError(
                f"cannot export {path}: DICOM needs the study ID of the patient (--patient-id)"
            )
        data = dicom_stl_bytes(v, f, patient_id=patient_id)
    else:
        data = mesh_bytes(v, f, fmt, vertex_colors=vertex_colors)
    atomic_write_bytes(path, data)
    return path
