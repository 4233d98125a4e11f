"""``--json`` on every ``bctscan store`` action: one document a script can read."""

from __future__ import annotations

import json

import pytest

from bctscan.cli import main
from bctscan.rig._capture_folder import write_capture
from tests.store.store_helpers import PASSWORD, fake_shot


@pytest.fixture
def env(monkeypatch, tmp_path):
    monkeypatch.setenv("BCTSCAN_STORE", str(tmp_path / "study"))
    monkeypatch.setenv("BCTSCAN_USER", "admin")
    monkeypatch.setenv("BCTSCAN_PASSWORD", PASSWORD)
    monkeypatch.setenv("BCTSCAN_NEW_PASSWORD", PASSWORD)
    return tmp_path


def _run(capsys, *argv: str) -> dict:
    assert main(["store", *argv, "--json"]) == 0
    out = capsys.readouterr().out
    return json.loads(out)  # the whole of stdout is one document


def test_every_action_reports_as_json(env, capsys, profile):
    doc = _run(capsys, "init")
    assert doc["admin"] == "admin" and "/study/" in doc["study"]
    assert _run(capsys, "add-operator", "kim", "--role", "nurse")["operator"]["role"] == "nurse"
    patient = _run(capsys, "add-patient", "J-1")["patient"]
    assert patient["study_id"] == "J-1"
    visit = _run(capsys, "add-visit", "J-1", "--kind", "pre-op", "--date", "2026-04-01")["visit"]
    assert visit["patient_id"] == patient["id"] and visit["kind"] == "pre-op"
    folder = write_capture(env / "cap", fake_shot(), profile)
    capture = _run(capsys, "ingest", str(folder.path), "--visit", visit["id"])["capture"]
    assert capture["visit_id"] == visit["id"]
    assert _run(capsys, "trash", "capture", capture["id"])["trashed"] == {
        "kind": "capture",
        "id": capture["id"],
    }
    assert _run(capsys, "restore", "capture", capture["id"])["restored"]["id"] == capture["id"]

    export = _run(capsys, "export", "-o", str(env / "out.zip"))["export"]
    assert (export["patients"], export["captures"], export["identified"]) == (1, 1, False)
    backup = _run(capsys, "backup", "-o", str(env / "backup"))["backup"]
    assert backup["captures"] == 1 and backup["files"] >= 3

    other = str(env / "other")
    assert main(["store", "init", "--store", other]) == 0
    capsys.readouterr()
    imported = _run(capsys, "import", str(env / "out.zip"), "--store", other)["imported"]
    assert (imported["patients"], imported["captures"]) == (1, 1) and imported[
        "files_verified"
    ] >= 3

    purged = _run(capsys, "purge", "--study-id", "J-1", "--yes")["purged"]
    assert purged["captures"] == 1 and purged["visits"] == 1


def test_json_error_is_still_one_line_on_stderr(env, capsys):
    """A refusal with ``--json`` exits non-zero with the message on stderr, nothing on stdout."""
    assert main(["store", "init"]) == 0
    capsys.readouterr()
    assert main(["store", "add-visit", "NOPE", "--kind", "pre-op", "--json"]) == 3
    captured = capsys.readouterr()
    assert (
        captured.out == "" and "no patient" in captured.err and len(captured.err.splitlines()) == 1
    )
