"""The study store: patients, visits, captures and results that are never lost.

A study is a database (SQLite by default, PostgreSQL by URL for a shared study server) plus
an archive folder of immutable, content-addressed files. Everything goes through
:class:`Study`; it hands back plain frozen records (:class:`Patient`, :class:`Visit`,
:class:`Capture`, :class:`StoredReconstruction`, ...), never database objects.

A tour (what the GUI does)
--------------------------
::

    from bctscan.store import Study, Identity
    study = Study.open()                      # default: $BCTSCAN_STORE or ~/.local/share/bctscan
    study = Study.open("/data/bct-study")     # a folder: study.sqlite + archive/
    study = Study.open("postgresql+psycopg2://scan@server/bct", archive="/mnt/bct-archive")
    study = Study.create("/data/new-study")   # a new study (and identity key file, if none)

``open`` never creates a study: a missing one raises ``StudyNotFoundError`` (a StoreError;
``err.path``), so a typo never starts an empty study; ``create`` (``bctscan store init``)
refuses an existing study (``StudyExistsError``) and any file that is not a bctscan study.
``open`` migrates the schema to the newest version (Alembic) and settles saves that a crash
interrupted (see :attr:`Study.recovery`).

Operators and login (roles ``"nurse"``, ``"researcher"``, ``"admin"``; argon2 hashes)::

    if not study.has_operators():                       # first run
        study.add_operator("admin", "long password", "admin")
    study.login("nurse.kim", "her password")            # every action is audited as her
    study.operator                                      # Operator(username=..., role=...)
    study.add_operator("nurse.kim", "...", "nurse")     # admins only
    study.set_password("nurse.kim", "a new phrase")     # admins; or your own with old_password=
    study.disable_operator("nurse.kim"); study.enable_operator("nurse.kim")   # admins only
    study.logout()

A refused login raises ``LoginError`` (one message for a wrong name, a wrong password and a
disabled account; an unknown name costs the same time). From the 3rd failure in a row a
name must wait ``min(2**(n-3), 30)`` s (``LoginThrottledError``, "try again in N s",
``retry_after_s``); after 10 it is locked (``AccountLockedError``) until an admin calls
``study.unlock_operator(name)`` (``bctscan store unlock``). Every failure is audited with the
name tried, never the password.

Patients are known by a pseudonymous study ID: 1-64 letters, digits or ``. _ -``, starting
with a letter or digit (:data:`STUDY_ID_RE`; :func:`check_study_id` refuses any other in the
words the command line and the app use too). Identifying fields (:class:`Identity`) are
optional, stored apart and only sealed (AES-GCM) with a key kept outside the study folder
(``$BCTSCAN_IDENTITY_KEY`` or ``~/.config/bctscan/identity.key``: see
:mod:`bctscan.store._identity`), readable only by nurses and admins (researchers get
StoreError), and never written into file names, folder names or de-identified exports.
Without the key everything but identity works; identity raises "identity locked: the key
file ... is not available"::

    p = study.find_or_create_patient(
        "BCT-0042", identity=Identity(name="...", birth_date=date(1961, 5, 2))
    )
    study.find_patient("BCT-0042")          # Patient or None
    study.patients()                        # [Patient, ...]
    study.identity(p)                       # Identity (nurse/admin; audited as a 'view')
    study.set_identity(p, Identity(...))

Visits (``"pre-op"``, ``"post-op"``, ``"follow-up"``), calibrations and captures::

    v = study.add_visit(p, "post-op", date(2026, 3, 31), notes="6 weeks after RT")
    cal = study.add_calibration(stereo_calibration)      # or the path of its JSON
    c = study.add_capture(v, shot, rig.profile, qa={"skew_ok": True, "saturated": 0.01},
                          calibration=cal)              # from a StereoShot
    c = study.add_capture(v, folder="captures/2026-03-31T10-02")   # or copy a capture folder
    study.visits(p); study.captures(v)                   # oldest first, trashed hidden
    folder = study.capture_folder(c)     # CaptureFolder, every checksum checked first
    folder.left_path, folder.read("left")
    study.read_capture_file(c, "left")   # bytes, checked

``add_capture`` returns only when the files are fsynced, checksummed and renamed into the
archive *and* the row is committed; a crash at any point leaves either nothing or the whole
capture. Raises StoreError (one line, says what to do) on a full disk and the like.

Reconstructions are stored under a key = SHA-256 of (capture and calibration checksums,
params, code version), so reprocessing adds a new result beside the old one::

    r = study.add_reconstruction(c, ply_bytes, params=params, metrics={"coverage": 0.93},
                                 timings=recon.timings, qa=recon.qa, calibration=cal)
    study.reconstructions(c)             # [StoredReconstruction, ...]
    study.mesh_bytes(r)                  # PLY bytes, checked; r.mesh_path is the file
    study.find_reconstruction(study.result_key(c, params, calibration=cal))   # cache lookup

Accepting a scan is one database transaction (its files written and placed first) that may
be repeated: what is already stored (the calibration, the capture, the result key) is
reused, the rest completed, the same records returned; a failure anywhere stores nothing of
it, and saving again finishes it. The visit's landmarks can go in the same transaction::

    saved = study.save_scan(v, "captures/2026-03-31T10-02", ply_bytes, params=params,
                            calibration="cal.json", capture_qa={"skew_ok": True},
                            metrics={"coverage": 0.93}, timings=recon.timings, qa=recon.qa)
    saved.capture, saved.calibration, saved.reconstruction
    study.accept_result(v, folder, ply_bytes, recon, calibration=cal,
                        landmarks=landmarks.as_dict())   # the app's Accept
    study.visit_landmarks(v)     # {"landmarks": ..., "placed_by", "placed_at", "reconstruction_id"}

Trash (recorded, reversible), audit, verify, export/import::

    study.trash(c); study.restore(c)     # also patients, visits, reconstructions, calibrations
    study.trashed()                      # what is in the trash
    study.audit(entity_id=p.id)          # [AuditEvent(at, username, action, ...)] researcher/admin
    report = study.verify()              # report.ok, report.problems, report.debris, .format()
    study.export("bct-0042.zip", patients=[p])            # de-identified zip + manifest + checksums
    study.export("bct-0042.zip", patients=[p], include_notes=True)   # ... with the visit notes
    study.export("all.zip", identified=True)              # admins only
    other.import_zip("bct-0042.zip")                      # same IDs, checked, admins only
    study.backup("/backups/bct-2026-03-31")               # consistent copy while in use (SQLite)
    Study.open_read_only("/backups/bct-2026-03-31").verify()   # writes nothing at all
    study.purge_patient(p, reason="consent withdrawn")    # final; admins only; leaves a tombstone
    study.close()                                         # or: with Study.open(...) as study:

The audit log is a hash chain that ``verify`` checks (an edited or deleted row is named);
events imported with an export are marked with their study (``AuditEvent.origin_study``).
De-identified exports follow DICOM PS3.15 Annex E (Basic profile, modified dates): dates
shifted by a secret whole-day offset per patient, serials and operators pseudonymised,
image metadata removed with pixels unchanged (:mod:`bctscan.store._deid`).

Records (frozen dataclasses, safe to pass between threads)::

    Patient(id, study_id, created_at, trashed_at)           .trashed
    Visit(id, patient_id, kind, date, notes, created_at, trashed_at)
    Capture(id, visit_id, sha256, path, captured_at, created_at, operator, qa, skew_s,
            rig_name, calibration_id, files={relpath: sha256}, trashed_at)
    StoredReconstruction(id, capture_id, calibration_id, key, params, code_version, mesh_sha256,
                   mesh_path, metrics, qa, timings, created_at, trashed_at)
    Calibration(id, sha256, calib_id, rms_px, label, path, created_at, trashed_at)

``Capture.path`` and ``StoredReconstruction.mesh_path`` are read-only files in the archive; read
them through ``capture_folder`` / ``read_capture_file`` / ``mesh_bytes``, which check the
checksums first. API methods take a record or its id string.

All errors a user can act on are :class:`bctscan.errors.StoreError` (or ``InputError`` for a
bad argument). A Study may be shared by threads (each call is its own transaction); two
processes may write to one study at once.
"""

from bctscan.store._common import STUDY_ID_RE, STUDY_ID_RULE, check_study_id
from bctscan.store._exchange import ExportSummary, ImportSummary
from bctscan.store._keys import result_key, result_key_for_files
from bctscan.store._models import ROLES, VISIT_KINDS
from bctscan.store._records import (
    AuditEvent,
    Calibration,
    Capture,
    Identity,
    Operator,
    Patient,
    SavedScan,
    StoredReconstruction,
    VerifyReport,
    Visit,
)
from bctscan.store._study import Study, default_location

__all__ = [
    "Study",
    "default_location",
    "Identity",
    "Operator",
    "Patient",
    "Visit",
    "Calibration",
    "Capture",
    "StoredReconstruction",
    "SavedScan",
    "AuditEvent",
    "VerifyReport",
    "ExportSummary",
    "ImportSummary",
    "ROLES",
    "VISIT_KINDS",
    "result_key",
    "result_key_for_files",
    "STUDY_ID_RE",
    "STUDY_ID_RULE",
    "check_study_id",
]
