"""``bctscan store ...`` end to end (in-process ``main`` for speed, one real subprocess)."""

from __future__ import annotations

import subprocess
import sys

import pytest

from bctscan.cli import main
from bctscan.rig._capture_folder import write_capture
from bctscan.store import Study
from tests.store.store_helpers import PASSWORD, fake_shot, tiny_calibration


@pytest.fixture
def env(monkeypatch, tmp_path):
    monkeypatch.setenv("BCTSCAN_STORE", str(tmp_path / "study"))
    monkeypatch.setenv("BCTSCAN_USER", "admin")
    monkeypatch.setenv("BCTSCAN_PASSWORD", PASSWORD)
    monkeypatch.setenv("BCTSCAN_NEW_PASSWORD", PASSWORD)
    return tmp_path


def test_cli_workflow(env, capsys, profile):
    assert main(["store", "init"]) == 0
    assert "created study" in capsys.readouterr().out
    assert main(["store", "init"]) != 0  # an existing study is refused, in one line
    err = capsys.readouterr().err
    assert (
        "a study already exists" in err
        and "nothing was changed" in err
        and len(err.splitlines()) == 1
    )
    assert main(["store", "add-operator", "kim", "--role", "nurse"]) == 0
    assert main(["store", "add-patient", "CLI-1"]) == 0
    pid = capsys.readouterr().out.strip().splitlines()[-1]
    assert main(["store", "add-visit", "CLI-1", "--kind", "pre-op", "--date", "2026-04-01"]) == 0
    vid = capsys.readouterr().out.strip()
    folder = write_capture(env / "cap", fake_shot(), profile)
    assert main(["store", "ingest", str(folder.path), "--visit", vid, "--qa", '{"ok": true}']) == 0
    cid = capsys.readouterr().out.strip()
    assert main(["store", "list"]) == 0
    out = capsys.readouterr().out
    assert "CLI-1" in out and vid in out and cid in out and "ok=True" in out
    assert main(["store", "list", "--paths"]) == 0
    assert "/archive/captures/" in capsys.readouterr().out
    assert main(["store", "list", "operators"]) == 0
    assert "kim" in capsys.readouterr().out
    assert main(["store", "verify"]) == 0
    assert capsys.readouterr().out.startswith("OK")
    assert main(["store", "trash", "capture", cid]) == 0
    assert main(["store", "list", "trash"]) == 0
    assert cid in capsys.readouterr().out
    assert main(["store", "restore", "capture", cid]) == 0
    assert main(["store", "export", "-o", str(env / "out.zip"), "--patient", "CLI-1"]) == 0
    assert "de-identified" in capsys.readouterr().out
    assert main(["store", "list", "audit"]) == 0
    assert "export" in capsys.readouterr().out
    # import elsewhere
    other = str(env / "other")
    assert main(["store", "init", "--store", other]) == 0
    assert main(["store", "import", str(env / "out.zip"), "--store", other]) == 0
    assert "1 captures" in capsys.readouterr().out
    assert main(["store", "verify", "--store", other, "--json"]) == 0
    with Study.open(other) as s:
        s.login("admin", PASSWORD)
        assert s.find_patient("CLI-1").id == pid


def test_cli_verify_reports_damage(env, capsys, profile):
    main(["store", "init"])
    with Study.open(env / "study") as s:
        s.login("admin", PASSWORD)
        c = s.add_capture(
            s.add_visit(s.find_or_create_patient("D-1"), "pre-op"), fake_shot(), profile
        )
    (c.path / "left.jpg").chmod(0o644)
    (c.path / "left.jpg").write_bytes(b"changed")
    capsys.readouterr()
    assert main(["store", "verify"]) == 1
    out = capsys.readouterr().out
    assert out.startswith("DAMAGED") and "left.jpg is altered" in out


def test_cli_errors_are_one_line_exit_2(env, capsys, monkeypatch):
    assert main(["store", "verify", "--store", str(env / "nothing")]) == 3
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "bctscan store init" in err
    main(["store", "init"])
    capsys.readouterr()
    monkeypatch.setenv("BCTSCAN_PASSWORD", "wrong password")
    assert main(["store", "list"]) == 3
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "login refused" in err
    monkeypatch.delenv("BCTSCAN_USER")
    assert main(["store", "list"]) == 3
    assert "--user" in capsys.readouterr().err
    monkeypatch.setenv("BCTSCAN_USER", "admin")
    monkeypatch.setenv("BCTSCAN_PASSWORD", PASSWORD)
    assert main(["store", "import", str(env / "missing.zip")]) == 3
    assert "does not exist" in capsys.readouterr().err
    assert main(["store", "add-visit", "NOPE", "--kind", "pre-op"]) == 3
    assert "no patient" in capsys.readouterr().err


def test_cli_subprocess(env):
    r = subprocess.run(
        [sys.executable, "-m", "bctscan", "store", "init"],
        capture_output=True,
        text=True,
        check=False,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    r = subprocess.run(
        [sys.executable, "-m", "bctscan", "store", "verify"],
        capture_output=True,
        text=True,
        check=False,
        timeout=120,
    )
    assert r.returncode == 0 and r.stdout.startswith("OK"), r.stderr


def test_default_location(monkeypatch, tmp_path):
    from bctscan.store import default_location

    monkeypatch.delenv("BCTSCAN_STORE", raising=False)
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "xdg"))
    assert default_location() == str(tmp_path / "xdg" / "bctscan")
    monkeypatch.delenv("XDG_DATA_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert default_location() == str(tmp_path / "home" / ".local" / "share" / "bctscan")
    monkeypatch.setenv("BCTSCAN_STORE", "postgresql+psycopg2://u@h/db")
    assert default_location() == "postgresql+psycopg2://u@h/db"


def test_list_as_json(env, capsys, profile):
    """``store list --json``: one document a script can read, the same content as the text."""
    import json

    assert main(["store", "init"]) == 0
    assert main(["store", "add-operator", "kim", "--role", "nurse"]) == 0
    assert main(["store", "add-patient", "CLI-J"]) == 0
    assert main(["store", "add-visit", "CLI-J", "--kind", "post-op", "--date", "2026-05-02"]) == 0
    vid = capsys.readouterr().out.strip().splitlines()[-1]
    folder = write_capture(env / "cap", fake_shot(), profile)
    assert main(["store", "ingest", str(folder.path), "--visit", vid]) == 0
    cid = capsys.readouterr().out.strip()
    assert main(["store", "list", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    (p,) = doc["patients"]
    assert (
        p["study_id"] == "CLI-J"
        and p["visits"][0]["id"] == vid
        and p["visits"][0]["kind"] == "post-op"
    )
    cap = p["visits"][0]["captures"][0]
    assert cap["id"] == cid and "path" not in cap and cap["reconstructions"] == []
    assert main(["store", "list", "operators", "--json"]) == 0
    ops = {o["username"]: o for o in json.loads(capsys.readouterr().out)["operators"]}
    assert ops["kim"]["role"] == "nurse" and "password_hash" not in ops["kim"]
    assert main(["store", "list", "audit", "--json"]) == 0
    assert any(e["action"] == "create" for e in json.loads(capsys.readouterr().out)["audit"])


def test_list_calibrations_without_a_recorded_error(env, capsys):
    """A calibration row without its reprojection error (an older or imported study) is
    listed as such, not a crash."""
    import sqlite3

    assert main(["store", "init"]) == 0
    cal = tiny_calibration()
    study = Study.open(env / "study")
    study.login("admin", PASSWORD)
    k = study.add_calibration(cal, label="rig A")
    study.close()
    (db,) = [p for p in (env / "study").rglob("*") if p.suffix in (".db", ".sqlite", ".sqlite3")]
    with sqlite3.connect(db) as con:
        con.execute("UPDATE calibration SET rms_px = NULL")
    capsys.readouterr()
    assert main(["store", "list", "calibrations"]) == 0
    line = capsys.readouterr().out.strip()
    assert line.startswith(k.id) and "rms not recorded" in line and "rig A" in line
