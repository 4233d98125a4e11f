#!/usr/bin/env bash
# The dependency floors of pyproject.toml, tested: a fresh venv with the oldest allowed
# numpy, scipy, OpenCV, scikit-image, trimesh, pydantic and SQLAlchemy, and the core's tests
# (reconstruction, calibration, assessment, store) run against them.
# (pyparsing as of matplotlib 3.8: newer releases warn on its calls, and the tests make
# warnings errors).
#   bash .ci/oldest.sh [VENV]      (default: .venv-oldest; about 8 minutes on 2 cores)
set -euo pipefail
cd "$(dirname "$0")/.."
venv=${1:-.venv-oldest}
python3 -m venv "$venv"
"$venv/bin/python" -m pip install -q --upgrade pip
"$venv/bin/python" -m pip install -q \
  "numpy==1.26.*" "scipy==1.11.*" "opencv-python-headless==4.8.*" "scikit-image==0.22.*" \
  "trimesh==4.0.*" "pydantic==2.5.*" "sqlalchemy==2.0.*" "matplotlib==3.8.*" "pyparsing==3.1.*"
"$venv/bin/python" -m pip install -q -e '.[sim,postgres]' pytest pytest-xvfb hypothesis rtree
"$venv/bin/python" -m pip list 2>/dev/null | grep -iE "^(numpy|scipy|opencv-python-headless|scikit-image|trimesh|pydantic|sqlalchemy) "
"$venv/bin/python" -m pytest -q -p no:cacheprovider -p no:pytestqt -m "not slow" \
  tests/recon tests/calib tests/assess tests/store tests/test_io.py
