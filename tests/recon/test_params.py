"""ReconstructionParams: frozen, validated, versioned, loadable from JSON and YAML."""

import json

import pydantic
import pytest

from bctscan.errors import InputError
from bctscan.recon import ReconstructionParams
from bctscan.recon._params import PARAMS_SCHEMA_VERSION


def test_defaults_frozen_and_versioned():
    p = ReconstructionParams()
    assert p.schema_version == PARAMS_SCHEMA_VERSION
    with pytest.raises(pydantic.ValidationError):
        p.gs_bandwidth = 0.5  # type: ignore[misc]


def test_extra_fields_and_bad_values_rejected():
    with pytest.raises(pydantic.ValidationError):
        ReconstructionParams(not_a_field=1)
    with pytest.raises(pydantic.ValidationError):
        ReconstructionParams(gs_bandwidth=1.5)
    with pytest.raises(pydantic.ValidationError):
        ReconstructionParams(min_period_px=50, max_period_px=40)


def test_load_json_and_yaml_roundtrip(tmp_path):
    p = ReconstructionParams(gs_bandwidth=0.5, mesh_row_step=3)
    for name in ("p.json", "p.yaml"):
        f = tmp_path / name
        p.save(f)
        assert ReconstructionParams.load(f) == p


def test_load_reports_the_file_and_field(tmp_path):
    f = tmp_path / "bad.json"
    f.write_text(json.dumps({"gs_bandwidth": "lots"}))
    with pytest.raises(InputError, match=r"bad\.json.*gs_bandwidth"):
        ReconstructionParams.load(f)
    g = tmp_path / "junk.yaml"
    g.write_text("- just\n- a list\n")
    with pytest.raises(InputError, match="junk.yaml"):
        ReconstructionParams.load(g)


@pytest.mark.parametrize("suffix", [".json", ".yaml"])
def test_a_file_of_a_newer_schema_is_refused_before_its_fields_are(tmp_path, suffix):
    newer = PARAMS_SCHEMA_VERSION + 1
    path = tmp_path / f"params{suffix}"
    # a newer schema may hold fields this bctscan does not know: the version is named, not them
    doc = {"schema_version": newer, "a_field_of_the_future": 1}
    path.write_text(json.dumps(doc))
    with pytest.raises(InputError) as exc:
        ReconstructionParams.load(path)
    msg = str(exc.value)
    assert f"reconstruction parameters {path} has schema version {newer}" in msg
    assert "written by a newer bctscan; update bctscan" in msg
    assert "a_field_of_the_future" not in msg
    with pytest.raises(pydantic.ValidationError, match=f"schema version {newer}"):
        ReconstructionParams.model_validate({"schema_version": newer})
    path.write_text(json.dumps({"schema_version": PARAMS_SCHEMA_VERSION, "gs_bandwidth": 0.5}))
    assert ReconstructionParams.load(path).gs_bandwidth == 0.5
