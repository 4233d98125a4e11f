"""The exposure and slide-intensity assistant on the virtual rig.

From a scene 2 stops over- or under-exposed at the cameras' settings, the assistant reaches a
pair the pipeline reconstructs as accurately as a well-exposed one, in at most 3 test pairs
(quarter size here; half size marked slow). Renders at quarter size take ~2 s a pair.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from bctscan.recon._assistant import (
    CameraMeasure,
    Exposure,
    ExposureLimits,
    SkinToneStore,
    plan_exposure,
    realise,
    run_assistant,
    scaled_slide,
)

SCALE = 0.25


def _scene(stops: float):
    from bctscan.sim import named_scene

    cfg = named_scene("default")
    return cfg.model_copy(
        update={
            "name": f"default{stops:+g}",
            "light": cfg.light.model_copy(update={"exposure": 2.0**stops}),
        }
    )


def _accuracy(world, pair):
    from bctscan.assess import surface_accuracy
    from bctscan.recon import reconstruct
    from bctscan.sim import ground_truth, true_calibration

    rec = reconstruct(pair[0], pair[1], true_calibration(world))
    return surface_accuracy(rec, ground_truth(world), max_vertices=20000)


@pytest.fixture(scope="module")
def reference():
    """Accuracy of the well-exposed default scene at quarter size (its own first test pair)."""
    from bctscan.rig import render_slide
    from bctscan.sim import virtual_rig

    rig = virtual_rig(_scene(0.0), 0, scale=SCALE)
    res = run_assistant(rig, render_slide(rig.world.profile.pattern), max_shots=1)
    assert res.converged, "the default scene at the virtual cameras' settings needs no change"
    return _accuracy(rig.world, res.pair)


def _converge(stops: float, scale: float = SCALE):
    from bctscan.rig import render_slide
    from bctscan.sim import virtual_rig

    rig = virtual_rig(_scene(stops), 0, scale=scale)
    res = run_assistant(rig, render_slide(rig.world.profile.pattern), max_shots=3)
    return rig, res


@pytest.mark.parametrize("stops", [2.0, -2.0])
def test_two_stops_off_converges_in_three_shots_to_normal_accuracy(stops, reference):
    from bctscan.rig import render_slide
    from bctscan.sim import virtual_rig

    # without the assistant: refused (over) or clearly worse (under)
    rig0 = virtual_rig(_scene(stops), 0, scale=SCALE)
    first = run_assistant(rig0, render_slide(rig0.world.profile.pattern), apply=False)
    assert not first.converged and not first.applied
    direction = math.copysign(1.0, stops)
    assert all(direction * p.off_stops > 1.0 for p in first.shots[0].plan.cameras.values())
    assert all(direction * p.change_stops < -1.0 for p in first.shots[0].plan.cameras.values())

    rig, res = _converge(stops)
    assert res.converged and res.applied, res.as_dict()
    assert len(res.shots) <= 3
    for m in res.shots[-1].measures.values():
        assert m.saturated == 0.0  # no skin pixel saturates
        assert 0.4 < m.white_level < 0.9
        assert m.contrast > 0.5
    # the cameras were really set, and the last pair was taken with what they read back
    for role in ("left", "right"):
        assert rig.world.exposure(role) == (res.exposures[role].shutter_s, res.exposures[role].iso)
    acc = _accuracy(rig.world, res.pair)
    assert acc.n_gross == 0
    assert acc.mean <= 1.15 * reference.mean, (acc.mean, reference.mean)
    assert acc.p95 <= 1.15 * reference.p95
    assert acc.coverage >= reference.coverage - 0.02


def test_under_exposed_pair_without_the_assistant_is_less_accurate(reference):
    """The test above could fail: 2 stops under, reconstructed as taken, is worse."""
    from bctscan.rig import render_slide
    from bctscan.sim import virtual_rig

    rig = virtual_rig(_scene(-2.0), 0, scale=SCALE)
    res = run_assistant(rig, render_slide(rig.world.profile.pattern), apply=False)
    acc = _accuracy(rig.world, res.pair)
    assert acc.mean > 1.2 * reference.mean


@pytest.mark.slow
@pytest.mark.parametrize("stops", [2.0, -2.0])
def test_two_stops_off_converges_at_half_size(stops):
    rig, res = _converge(stops, 0.5)
    assert res.converged and len(res.shots) <= 3
    acc = _accuracy(rig.world, res.pair)
    assert acc.n_gross == 0 and acc.mean < 0.15


def test_slide_white_level_dims_the_stripes_in_the_virtual_rig():
    """alpha scales the projector's white light (not the room's) in the renderer."""
    from bctscan.rig import render_slide
    from bctscan.sim import World

    w = World(_scene(0.0), 0, SCALE)
    slide = render_slide(w.profile.pattern)
    full = w.render_linear(w.rig.left, "pattern")
    half = w.render_linear(w.rig.left, scaled_slide(slide, 0.5))
    off = w.render_linear(w.rig.left, "off")
    lit = (full - off)[..., 1] > 0.05
    ratio = (half - off)[..., 1][lit] / (full - off)[..., 1][lit]
    assert np.median(ratio) == pytest.approx(0.5, abs=0.01)
    # the full-white slide is the pattern itself: identical render
    assert np.array_equal(w.render_linear(w.rig.left, scaled_slide(slide, 1.0)), full)


def _measure(white, sat=0.0, clipped=False):
    return CameraMeasure(
        "left",
        "ok",
        white_level=white,
        white_clipped=clipped,
        saturated=sat,
        dark_level=0.05,
        contrast=0.7,
        area_fraction=0.2,
        period_px=10.0,
    )


def test_plan_prefers_exposure_and_dims_the_slide_only_at_the_limit():
    limits = ExposureLimits()
    cur = {"left": Exposure(1 / 60, 200), "right": Exposure(1 / 60, 200)}
    # 1.4 stops too bright: the cameras can go 2 stops darker, the slide stays at full white
    plan = plan_exposure({"left": _measure(1.85), "right": _measure(1.85)}, cur)
    assert not plan.done and plan.alpha_proposed == 1.0
    assert plan.cameras["left"].change_stops == pytest.approx(-1.4, abs=0.2)
    # 3.5 stops too bright: darkest settings, and the slide takes the rest
    plan = plan_exposure({"left": _measure(7.9, 0.4, True), "right": _measure(7.9, 0.4, True)}, cur)
    darkest = limits.darkest
    assert plan.cameras["left"].proposed == darkest
    want = math.log2(0.7 / 7.9)
    got = plan.cameras["left"].proposed.stops - cur["left"].stops + math.log2(plan.alpha_proposed)
    assert got == pytest.approx(want, abs=0.1)
    assert 0.2 < plan.alpha_proposed < 0.6
    # one camera brighter than the other: each its own exposure
    plan = plan_exposure({"left": _measure(0.7), "right": _measure(0.18)}, cur)
    assert plan.cameras["left"].ok and not plan.cameras["right"].ok
    assert plan.cameras["left"].proposed == cur["left"]
    assert plan.cameras["right"].change_stops == pytest.approx(2.0, abs=0.2)
    # within the aim and nothing clipped: done, nothing changes
    plan = plan_exposure({"left": _measure(0.65), "right": _measure(0.75)}, cur)
    assert plan.done and all(p.change_stops == 0 for p in plan.cameras.values())
    # a single saturated skin pixel is never accepted
    plan = plan_exposure({"left": _measure(0.65, sat=1e-5), "right": _measure(0.65)}, cur)
    assert not plan.done and plan.cameras["left"].change_stops < 0


def test_plan_says_when_the_limits_cannot_reach():
    cur = {"left": Exposure(1 / 60, 200), "right": Exposure(1 / 60, 200)}
    plan = plan_exposure({"left": _measure(0.005), "right": _measure(0.7)}, cur)
    assert not plan.reachable
    assert any("open the aperture" in n for n in plan.cameras["left"].notes)
    assert plan.cameras["left"].proposed == ExposureLimits().brightest


def test_realise_uses_shutter_before_iso_in_third_stops():
    limits = ExposureLimits()
    e = realise(Exposure(1 / 60, 100).stops, limits)
    assert (e.shutter_text, e.iso) == ("1/60", 100)
    e = realise(Exposure(1 / 30, 400).stops, limits)
    assert (e.shutter_text, e.iso) == ("1/30", 400)
    e = realise(-10.0, limits)
    assert e == limits.darkest and e.shutter_text == "1/125"


def test_black_and_white_pictures_are_measured_not_refused():
    from bctscan.recon._assistant import measure_picture

    black = measure_picture(np.zeros((200, 300), np.uint8), "left")
    white = measure_picture(np.full((200, 300), 255, np.uint8), "right")
    assert (black.status, white.status) == ("black", "white")
    cur = {"left": Exposure(1 / 60, 200), "right": Exposure(1 / 60, 200)}
    plan = plan_exposure({"left": black, "right": white}, cur)
    assert plan.cameras["left"].change_stops > 2 and plan.cameras["right"].change_stops < -1


def test_store_remembers_a_patient_and_their_class(tmp_path):
    from bctscan.recon._assistant import AssistantResult

    store = SkinToneStore.beside(tmp_path / "rig.json")
    assert store.path == tmp_path / "rig.exposure.json"
    assert store.start("P-1") is None
    ex = {"left": Exposure(1 / 30, 400), "right": Exposure(1 / 30, 500)}
    res = AssistantResult([], True, True, ex, 0.9, -3.6, "dark")
    assert store.remember("P-1", res)
    again = SkinToneStore(store.path)
    assert again.patient_class("P-1") == "dark"
    assert again.start("P-1") == (ex, 0.9)
    assert again.start("P-2", "dark") == (ex, 0.9)  # a new patient of the same class
    assert again.start("P-2") is None
    assert not again.remember("P-3", AssistantResult([], False, True, ex, 1.0, float("nan"), ""))
    (tmp_path / "bad.json").write_text("{")
    from bctscan.errors import InputError

    with pytest.raises(InputError, match="not readable JSON"):
        SkinToneStore(tmp_path / "bad.json")


def test_remembered_settings_start_right(tmp_path):
    """A patient seen before: the first test pair is already good."""
    from bctscan.rig import render_slide
    from bctscan.sim import virtual_rig

    rig, res = _converge(-2.0)
    store = SkinToneStore(tmp_path / "s.json")
    assert store.remember("P-9", res)
    rig2 = virtual_rig(_scene(-2.0), 0, scale=SCALE)
    again = run_assistant(rig2, render_slide(rig2.world.profile.pattern), start=store.start("P-9"))
    assert again.converged and len(again.shots) == 1
    assert again.skin_class == res.skin_class


def test_cli_applies_on_the_virtual_rig_and_remembers_the_patient(tmp_path, capsys):
    import json

    from bctscan.cli import main
    from bctscan.rig import RigProfile

    RigProfile(kind="virtual").save(tmp_path / "rig.json")
    _scene(2.0).save(tmp_path / "over.json")
    common = [
        "exposure",
        "--rig",
        str(tmp_path / "rig.json"),
        "--scene",
        str(tmp_path / "over.json"),
        "--scale",
        str(SCALE),
        "--json",
    ]
    assert main(common) == 0  # a proposal only
    out = json.loads(capsys.readouterr().out)
    assert (
        out["rig"] == "virtual"
        and not out["applied"]
        and not out["converged"]
        and out["shots_used"] == 1
    )
    assert out["exposures"]["left"]["stops"] < out["shots"][0]["exposures"]["left"]["stops"] - 1
    assert not (tmp_path / "rig.exposure.json").exists()

    assert main(common + ["--apply", "--patient", "P-3"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["applied"] and out["converged"] and out["shots_used"] <= 3 and out["remembered"]
    assert out["shots"][-1]["measures"]["left"]["saturated"] == 0
    store = SkinToneStore(tmp_path / "rig.exposure.json")
    assert store.patient_class("P-3") == out["skin_class"] != ""

    assert main(common + ["--apply", "--max-shots", "0"]) == 3
    assert "--max-shots must be at least 1" in capsys.readouterr().err


def test_a_dslr_that_sets_and_reads_back_its_settings_is_driven_through_them():
    """A camera with configure()/read_settings() (the gphoto2 DSLRs): the proposal is set as
    profile settings with only shutter and ISO changed, and what it read back is used."""
    from bctscan.exposure_controls import SettingsControl
    from bctscan.rig import CameraSettings
    from bctscan.rig._settings import SettingResult, SettingsReport

    class Dslr:
        name = "left"

        def __init__(self):
            self.asked = []
            self.now = ("1/60", "200")

        def _report(self):
            return SettingsReport(
                "left",
                "D70",
                "123",
                [
                    SettingResult("shutter", None, "shutterspeed", self.now[0], "kept"),
                    SettingResult("iso", None, "iso", self.now[1], "kept"),
                ],
            )

        def read_settings(self):
            return self._report()

        def configure(self, settings):
            self.asked.append(settings)
            self.now = (
                settings.shutter,
                "125" if settings.iso == 100 else str(settings.iso),
            )  # its nearest
            return self._report()

    cam = Dslr()
    ctl = SettingsControl(cam, CameraSettings(white_balance="cloudy"))
    assert ctl.exposure() == (1 / 60, 200.0)
    assert ctl.set_exposure(1 / 80, 100) == (1 / 80, 125.0)  # what the camera took
    asked = cam.asked[-1]
    assert (asked.shutter, asked.iso, asked.white_balance) == ("1/80", 100, "cloudy")
