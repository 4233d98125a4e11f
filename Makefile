# The README's two commands: `make demo` and `make test`. Both create/reuse .venv themselves.
# `make test` runs the checks first (`make lint`); a failing check fails it.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint check docs mypy-next venv bench screenshots bundle clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[test]'
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(BIN)/bctscan demo --out demo-output

test: $(STAMP) lint
	@bash .ci/system-deps.sh
	$(BIN)/python -m pytest -q -p no:cacheprovider

# >>> NOT YET EVERY FILE >>> The files under the lint, format and docstring gates today: those
# that were not being changed by other work when the gates were set up (mypy's counterpart is
# the NOT YET EVERY MODULE block in pyproject.toml). To widen to the whole tree in one step:
#   LINT_PATHS := .
#   NUMPYDOC_PATHS := $(sort $(shell find bctscan/recon bctscan/calib bctscan/sim -name '*.py')) \
#       bctscan/io.py bctscan/errors.py bctscan/constants.py bctscan/matrix.py
# then `ruff format . && ruff check --fix .` once (CONTRIBUTING.md, "Widening the lint gate").
LINT_PATHS := bctscan/__init__.py bctscan/_api.py bctscan/_cvcompat.py bctscan/constants.py \
	bctscan/errors.py bctscan/io.py bctscan/matrix.py bctscan/calib/__init__.py \
	bctscan/calib/_charuco.py bctscan/calib/_corners.py bctscan/calib/_format.py \
	bctscan/calib/_opencv_export.py bctscan/calib/_session.py bctscan/calib/_stereo.py \
	bctscan/calib/_uncertainty.py bctscan/recon/__init__.py bctscan/recon/_bias.py \
	bctscan/recon/_centres.py bctscan/recon/_debug.py bctscan/recon/_edges.py \
	bctscan/recon/_exposure.py bctscan/recon/_gabor.py bctscan/recon/_gottlieb_shu.py \
	bctscan/recon/_highpass.py bctscan/recon/_image_stages.py bctscan/recon/_labels.py \
	bctscan/recon/_landmark.py bctscan/recon/_mesh.py bctscan/recon/_pair_stages.py \
	bctscan/recon/_pencil.py bctscan/recon/_pipeline.py bctscan/recon/_qa.py \
	bctscan/recon/_rectify.py bctscan/recon/_result.py bctscan/recon/_stripe_area.py \
	bctscan/recon/_swap.py bctscan/recon/_triangulate.py bctscan/cli/demo.py bctscan/cli/sim.py \
	bctscan/cli/pattern.py bctscan/cli/calibrate.py bctscan/cli/calib.py bctscan/cli/reconstruct.py \
	bctscan/cli/batch.py bctscan/cli/gui.py tests/__init__.py tests/conftest.py \
	tests/fixtures_assess.py tests/fixtures_calib.py tests/fixtures_charuco.py \
	tests/fixtures_raw.py tests/fixtures_sim.py tests/virtual_torso.py tests/test_public_api.py \
	docs/api/conf.py bctscan/sim bctscan/recon/_assistant.py bctscan/cli/exposure.py \
	ui/projector.py ui/settings.py ui/settings_dialog.py ui/calib_wizard.py \
	ui/__init__.py ui/accounts.py ui/app.py ui/errors.py ui/flow.py ui/lock.py ui/login.py \
	ui/logsetup.py ui/menus.py ui/model.py ui/offline.py ui/patient.py ui/processing.py \
	ui/procworker.py ui/reprocess.py ui/review.py ui/rigs.py ui/study.py ui/study_access.py \
	ui/studyloc.py ui/validation.py ui/verdict.py ui/window_common.py ui/workers.py \
	tests/ui/conftest.py tests/ui/test_accounts_and_lock.py tests/ui/test_flow.py \
	tests/ui/test_housekeeping.py tests/ui/test_keyboard.py tests/ui/test_layout.py \
	tests/ui/test_main_window.py tests/ui/test_patient_header.py \
	tests/ui/test_progress_and_words.py tests/ui/test_projector.py \
	tests/ui/test_qa_and_study.py tests/ui/test_rigs.py tests/ui/test_session.py \
	tests/ui/test_shell.py tests/ui/test_tools.py \
	bench/bench_assistant.py bench/bench_matrix.py bench/bench_pipeline.py bench/bench_render.py \
	bench/run_all.py bench/sgbm_peer.py installers/entry_cli.py installers/entry_gui.py \
	installers/make_icon.py tests/test_house_rules.py tests/test_io.py tests/calib tests/recon \
	tests/sim tests/cli/test_assess_cli.py tests/cli/test_conventions.py tests/cli/test_demo.py \
	tests/cli/test_extras.py bctscan/recon/_params.py bctscan/recon/_capture_qa.py \
	bctscan/rig/__init__.py bctscan/rig/_capture.py \
	bctscan/rig/_check.py bctscan/rig/_faults.py bctscan/rig/_inventory.py \
	bctscan/rig/_preview.py bctscan/rig/_registry.py bctscan/rig/_rig.py \
	bctscan/rig/_settings.py bctscan/rig/_trigger.py bctscan/rig/capture_folder.py \
	bctscan/rig/devices.py bctscan/rig/discover.py bctscan/rig/gphoto.py bctscan/rig/pattern.py \
	bctscan/rig/replay.py bctscan/cli/rig.py bctscan/cli/capture.py tests/rig \
	tests/cli/test_rig_cli.py bctscan/store bctscan/_json.py bctscan/_progress.py bctscan/_models.py \
	bctscan/cli/store.py tests/store bctscan/batch bctscan/validate.py tests/batch \
	ui/exposure_check.py tests/ui/test_exposure_check.py tests/ui/test_app_capture.py \
	bctscan/assess bctscan/cli/assess.py bctscan/cli/measure.py bctscan/cli/followup.py \
	bctscan/cli/export.py bctscan/cli/report.py tests/assess \
	bctscan/report tests/report bench/bench_measures.py \
	ui/result.py ui/landmark_picker.py tests/ui/test_result_plots.py \
	tests/ui/test_result_safety.py tests/ui/test_landmark_picking.py
NUMPYDOC_PATHS := bctscan/__init__.py bctscan/_api.py bctscan/_cvcompat.py \
	bctscan/cli/demo.py bctscan/cli/sim.py bctscan/cli/pattern.py bctscan/cli/calibrate.py \
	bctscan/cli/calib.py bctscan/cli/reconstruct.py bctscan/cli/batch.py bctscan/cli/gui.py \
	bctscan/calib/__init__.py bctscan/calib/_charuco.py bctscan/calib/_corners.py \
	bctscan/calib/_format.py bctscan/calib/_opencv_export.py bctscan/calib/_session.py \
	bctscan/calib/_stereo.py bctscan/calib/_uncertainty.py bctscan/constants.py bctscan/errors.py \
	bctscan/io.py bctscan/matrix.py bctscan/recon/__init__.py bctscan/recon/_bias.py \
	bctscan/recon/_centres.py bctscan/recon/_debug.py bctscan/recon/_edges.py \
	bctscan/recon/_exposure.py bctscan/recon/_gabor.py bctscan/recon/_gottlieb_shu.py \
	bctscan/recon/_highpass.py bctscan/recon/_image_stages.py bctscan/recon/_labels.py \
	bctscan/recon/_landmark.py bctscan/recon/_mesh.py bctscan/recon/_pair_stages.py \
	bctscan/recon/_pencil.py bctscan/recon/_pipeline.py bctscan/recon/_qa.py \
	bctscan/recon/_rectify.py bctscan/recon/_result.py bctscan/recon/_stripe_area.py \
	bctscan/recon/_swap.py bctscan/recon/_triangulate.py bctscan/sim/__init__.py \
	bctscan/sim/_arms.py bctscan/sim/_calibration.py bctscan/sim/_camera.py \
	bctscan/sim/_config.py bctscan/sim/_mannequin.py bctscan/sim/_matrix.py \
	bctscan/sim/_render.py bctscan/sim/_simulate.py bctscan/sim/_skin.py bctscan/sim/_stripes.py \
	bctscan/sim/_true_calib.py bctscan/sim/_truth.py bctscan/sim/_virtual_rig.py \
	bctscan/recon/_assistant.py bctscan/cli/exposure.py bctscan/_json.py bctscan/_progress.py \
	bctscan/_models.py bctscan/store/__init__.py bctscan/store/_backup.py \
	bctscan/store/_common.py bctscan/store/_keys.py bctscan/store/_purge.py \
	bctscan/store/_landmarks.py bctscan/store/_records.py bctscan/store/_export.py \
	bctscan/store/_verify.py bctscan/store/_audit.py bctscan/store/_identity.py \
	bctscan/store/migrations/__init__.py bctscan/store/migrations/env.py \
	bctscan/store/migrations/versions/__init__.py \
	bctscan/store/migrations/versions/r0001_initial.py \
	bctscan/store/migrations/versions/r0002_notes_timings.py \
	bctscan/store/migrations/versions/r0003_audit_export.py \
	bctscan/store/migrations/versions/r0004_identity_login.py bctscan/batch/__init__.py \
	bctscan/batch/_jobs.py bctscan/batch/_run.py bctscan/validate.py bctscan/rig/__init__.py \
	bctscan/rig/_faults.py bctscan/rig/_inventory.py bctscan/rig/_preview.py \
	bctscan/rig/_registry.py bctscan/rig/_rig.py bctscan/rig/devices.py bctscan/rig/discover.py \
	bctscan/rig/pattern.py bctscan/rig/replay.py bctscan/rig/_check.py bctscan/recon/_params.py \
	bctscan/recon/_capture_qa.py bctscan/cli/capture.py bctscan/rig/_trigger.py \
	bctscan/rig/_capture.py bctscan/rig/gphoto.py bctscan/rig/_settings.py \
	bctscan/rig/capture_folder.py bctscan/cli/rig.py \
	bctscan/assess/__init__.py bctscan/assess/_accuracy.py bctscan/assess/_closest.py \
	bctscan/assess/_compare.py bctscan/assess/_contour.py bctscan/assess/_followup.py \
	bctscan/assess/_landmarks.py bctscan/assess/_measures.py bctscan/assess/_reference.py \
	bctscan/assess/_side_camera.py bctscan/assess/_side_image.py bctscan/assess/_silhouette.py \
	bctscan/assess/_surface_check.py bctscan/assess/_validation.py bctscan/cli/assess.py \
	bctscan/cli/measure.py bctscan/cli/followup.py bctscan/cli/export.py bctscan/cli/report.py \
	bctscan/report/__init__.py bctscan/report/_export.py bctscan/report/_pdf.py \
	bctscan/report/_plots.py bctscan/report/_validation.py bctscan/report/_visit.py
# <<< NOT YET EVERY FILE <<<

# The checks, with the tools already in .venv (offline; pre-commit runs this too). Rules:
# pyproject.toml [tool.ruff], [tool.mypy], [tool.importlinter], [tool.numpydoc_validation].
check:
	$(BIN)/ruff check $(LINT_PATHS)
	$(BIN)/ruff format --check $(LINT_PATHS)
	$(BIN)/mypy
	$(BIN)/lint-imports
	$(BIN)/numpydoc lint $(NUMPYDOC_PATHS)

lint: $(STAMP) check

# what mypy's strict mode still finds in the next package to make strict (not a gate; the
# project's config would ignore it, so this run uses none)
mypy-next: $(STAMP)
	-$(BIN)/mypy --config-file /dev/null --python-version 3.11 --strict --ignore-missing-imports \
		--follow-imports=silent -p bctscan.assess

# the API reference from the docstrings, into build/docs (warnings are errors; no network)
docs: $(STAMP)
	$(BIN)/python -m sphinx -W --keep-going -q -b html -d build/docs-doctrees docs/api build/docs

bench: $(STAMP)
	$(BIN)/python bench/run_all.py

screenshots: $(STAMP)
	$(BIN)/python -m pytest -q tests/ui -k screenshot --screenshots docs/screenshots

# the one-folder app dist/bctscan/ (bctscan + bctscan-gui) for this platform; see installers/README.md
bundle: $(STAMP)
	$(BIN)/python -c 'import PyInstaller' 2>/dev/null || $(BIN)/python -m pip install -q pyinstaller
	$(BIN)/python -m PyInstaller --noconfirm --clean --log-level WARN \
		--distpath dist --workpath build/pyinstaller installers/bctscan.spec

clean:
	rm -rf $(VENV) demo-output build dist *.egg-info .mypy_cache .ruff_cache
