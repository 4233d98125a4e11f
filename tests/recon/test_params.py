"""ReconstructionParams: frozen, validated, versioned, loadable from JSON and YAML."""

import json

import pydantic
import pytest

from bctscan.constants import SCHEMA_VERSION
from bctscan.errors import InputError
from bctscan.recon import ReconstructionParams


def test_defaults_frozen_and_versioned():
    p = ReconstructionParams()
    assert p.schema_version == SCHEMA_VERSION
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
