"""One study-ID rule: the Study API, the command line and the app refuse the same IDs alike."""

from __future__ import annotations

import pytest

from bctscan.cli import main
from bctscan.errors import InputError
from bctscan.store import STUDY_ID_RE, Study, check_study_id
from tests.store.store_helpers import PASSWORD

REFUSED = ["A" * 65, "BCT 0042", "-BCT-0042", ".hidden", "", "BCT/0042", "Müller"]
ACCEPTED = ["A" * 64, "A" * 41, "BCT-0042", "bct_0042.v2", "7"]


@pytest.fixture
def folder(tmp_path, monkeypatch):
    """A SQLite study with an admin; the command line logs in as that admin."""
    loc = tmp_path / "study"
    with Study.create(loc) as s:
        s.add_operator("admin", PASSWORD, "admin")
    monkeypatch.setenv("BCTSCAN_USER", "admin")
    monkeypatch.setenv("BCTSCAN_PASSWORD", PASSWORD)
    return loc


@pytest.mark.parametrize("study_id", REFUSED)
def test_cli_and_study_api_refuse_an_id_with_the_same_message(folder, capsys, study_id):
    with Study.open(folder) as s:
        s.login("admin", PASSWORD)
        with pytest.raises(InputError) as api:
            s.find_or_create_patient(study_id)
        assert s.patients() == []
    assert str(api.value).startswith(f"study ID {study_id!r} must be 1-64 letters")
    assert main(["store", "add-patient", "--store", str(folder), "--", study_id]) == 3
    assert capsys.readouterr().err == f"bctscan store: error: {api.value}\n"
    with Study.open(folder) as s:
        s.login("admin", PASSWORD)
        assert s.patients() == []  # nothing was created by either
    assert STUDY_ID_RE.match(study_id) is None  # the pattern the app checks as it is typed


@pytest.mark.parametrize("study_id", ACCEPTED)
def test_ids_up_to_64_characters_are_accepted_everywhere(folder, capsys, study_id):
    assert check_study_id(study_id) == study_id and STUDY_ID_RE.match(study_id)
    assert main(["store", "add-patient", "--store", str(folder), "--", study_id]) == 0
    pid = capsys.readouterr().out.strip()
    with Study.open(folder) as s:
        s.login("admin", PASSWORD)
        assert s.find_or_create_patient(study_id).id == pid  # the same patient, found again
