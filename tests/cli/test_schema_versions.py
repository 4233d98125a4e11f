"""Each file format has its own schema version: a file written by a newer bctscan is refused
with one line naming the file, its version and what to do, and is never overwritten."""

from __future__ import annotations

import json

from bctscan.cli import main
from bctscan.rig import RigProfile
from bctscan.sim import SceneConfig


def _newer(model) -> int:
    return model.model_fields["schema_version"].default + 1


def test_a_rig_profile_of_a_newer_schema_is_refused_and_kept(tmp_path, capsys):
    path = tmp_path / "rig.json"
    newer = _newer(RigProfile)
    doc = {**RigProfile().model_dump(mode="json"), "schema_version": newer, "new_field": True}
    path.write_text(json.dumps(doc))
    before = path.read_bytes()
    rc = main(["rig", "assign", "--left", "A", "--right", "B", "--offline", "--profile", str(path)])
    err = capsys.readouterr().err
    assert rc == 3
    assert f"rig profile {path} has schema version {newer}" in err
    assert "update bctscan" in err and "new_field" not in err
    assert path.read_bytes() == before  # an older bctscan does not write over a newer profile


def test_a_scene_of_a_newer_schema_is_refused(tmp_path, capsys):
    path = tmp_path / "scene.json"
    assert main(["sim", "-o", str(tmp_path / "unused"), "--write-config", str(path)]) == 0
    capsys.readouterr()
    doc = json.loads(path.read_text())
    assert doc["schema_version"] == SceneConfig.model_fields["schema_version"].default
    path.write_text(json.dumps({**doc, "schema_version": _newer(SceneConfig)}))
    assert main(["sim", "--config", str(path), "-o", str(tmp_path / "cap")]) == 3
    err = capsys.readouterr().err
    assert f"scene config {path} has schema version {_newer(SceneConfig)}" in err
    assert not (tmp_path / "cap").exists()
    # the rig profile inside a scene is its own format, with its own version
    doc["rig"]["schema_version"] = _newer(RigProfile)
    path.write_text(json.dumps(doc))
    assert main(["sim", "--config", str(path), "-o", str(tmp_path / "cap")]) == 3
    err = capsys.readouterr().err
    assert f"scene config {path}: rig" in err
    assert f"RigProfile has schema version {_newer(RigProfile)}" in err
