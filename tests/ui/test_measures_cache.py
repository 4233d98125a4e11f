"""The measures the app keeps on this workstation do not outlive a purged patient's results
(a real SQLite study; no window)."""

from __future__ import annotations

import os
from pathlib import Path

from bctscan.rig._profile import RigProfile
from bctscan.store import Study
from tests.store.store_helpers import PASSWORD, fake_shot


def _result(study, study_id: str, i: int):
    p = study.find_or_create_patient(study_id)
    c = study.add_capture(study.add_visit(p, "pre-op", "2026-01-05"), fake_shot(i), RigProfile())
    return study.add_reconstruction(c, b"ply\nend_header\n" + os.urandom(32), params={})


def test_a_purged_patient_s_kept_measures_are_deleted_at_the_next_login(tmp_path):
    from bctscan_ui.measures_cache import cached_measures, keep_measures
    from bctscan_ui.study import StudyAdapter

    s = Study.open(tmp_path / "study", create=True)
    s.add_operator("admin", PASSWORD, "admin")
    s.login("admin", PASSWORD)
    gone, kept = _result(s, "PURGE-1", 1), _result(s, "KEEP-1", 2)
    found = {"measures": {"volume_ml": {"left": 612.0}}, "landmarks": {}}
    keep_measures(s.uuid, gone.id, "k-gone", found)
    keep_measures(s.uuid, kept.id, "k-kept", found)
    files = sorted(p.name for p in (Path(os.environ["XDG_CACHE_HOME"]) / "bctscan").rglob("*.json"))
    assert len(files) == 2 and any(f.startswith(gone.id) for f in files)
    # an entry of the earlier layout (no study, no result in its name): cannot be checked
    legacy = Path(os.environ["XDG_CACHE_HOME"]) / "bctscan" / "measures" / "0123abcd.json"
    legacy.write_text("{}")

    s.purge_patient("PURGE-1", reason="consent withdrawn")
    s.logout()
    StudyAdapter(s).login("admin", PASSWORD)  # what the app's login screen calls

    left = [p.name for p in (Path(os.environ["XDG_CACHE_HOME"]) / "bctscan").rglob("*.json")]
    assert left and all(name.startswith(kept.id) for name in left), left  # legacy gone too
    assert cached_measures(s.uuid, gone.id, "k-gone") is None
    assert cached_measures(s.uuid, kept.id, "k-kept") == found
    s.close()
