"""The information floor (analysis/floor.py): its information against finite differences of the
projection, its stop-rule probability against closed forms, its monotonicity in the noise and the
tolerance, and its place in analyse's output and in a campaign's table and report."""

import csv
import json
import logging
import math
import os

import numpy as np
import pytest

from conftest import RESULTS_TABLE_TAIL, scenario_path
from partial_servo.analysis import floor
from partial_servo.campaign import load_campaign
from partial_servo.campaign.runner import TABLE, read_table, run_campaign
from partial_servo.campaign.trial import trial_floor
from partial_servo.cli import main
from partial_servo.maths import estimating
from partial_servo.report.campaign_report import campaign_report, write_campaign_report
from partial_servo.scenario import load_scenario, variant

ROD = load_scenario(scenario_path("rod_3d_fewest_looks.yaml"))
POINT = load_scenario(scenario_path("point_2d_fewest_looks.yaml"))
# A start off the file's own, with a wrong belief of r and f and an image noise of its own.
ROD_START = {
    "task.p0": [0.04, -0.03, 0.06, -0.2, 0.3],
    "camera.theta0": 0.6,
    "calibration.r_error": 0.12,
    "calibration.f_error": -0.08,
    "camera.pixel_noise": 1.0,
}


def looks(scenario, **changes):
    return floor.information_floor(variant(scenario, changes, warn=False)).looks


def finite_difference_information(model, x, theta, step=1e-6):
    """H^T R^-1 H with H = dh/dx and G = dh/dv by central differences of predict_measurement."""
    n, k = x.size, model.noise_size

    def h(state, noise):
        E, valid = estimating.predict_measurement(model, state[None], np.array([theta]), noise[None])
        assert valid[0]
        return E[0]

    zero = np.zeros(k)
    H = np.column_stack([(h(x + step * e, zero) - h(x - step * e, zero)) / (2 * step) for e in np.eye(n)])
    G = np.column_stack([(h(x, step * e) - h(x, -step * e)) / (2 * step) for e in np.eye(k)])
    R = model.pixel_noise**2 * G @ G.T + estimating.MIN_VARIANCE * np.eye(len(G))
    return H.T @ np.linalg.solve(R, H)


@pytest.mark.parametrize("scenario", [ROD, POINT], ids=["rod", "point"])
def test_the_information_of_a_look_matches_finite_differences_of_the_projection(scenario):
    scenario = variant(scenario, {"calibration.r_error": 0.1, "calibration.f_error": -0.05}, warn=False)
    model = floor.true_model(scenario, 0.7)
    x = floor.true_state(scenario, scenario.task.p0)[0]
    information, valid = floor.view_information(model, x[None], [0.3])
    expected = finite_difference_information(model, x, 0.3)
    assert valid[0]
    np.testing.assert_allclose(information[0], expected, rtol=1e-5, atol=1e-6 * np.max(np.abs(expected)))
    # The goal's looks, read from the interpolation table, against finite differences too.
    goal = floor.true_state(scenario, np.zeros(scenario.task.maths.pose_size))[0]
    for theta in (-2.1, 0.05, 1.3):
        expected = finite_difference_information(model, goal, theta)
        table = floor.goal_information(scenario, 0.7, [theta])[0]
        np.testing.assert_allclose(table, expected, rtol=1e-5, atol=1e-6 * np.max(np.abs(expected)))


def test_the_table_of_the_goal_and_the_looks_one_by_one_give_the_same_floor(monkeypatch):
    scenario = variant(ROD, ROD_START, warn=False)
    assert floor.goal_table(scenario) is not None
    with_table = floor.accumulated_information(scenario, 20)
    expected = floor.information_floor(scenario, curve=True)
    monkeypatch.setattr(floor, "HARMONIC_TOLERANCE", 0.0)  # no table stands: each look is linearised
    monkeypatch.setattr(floor, "_TABLES", {})
    assert floor.goal_table(scenario) is None
    np.testing.assert_allclose(floor.accumulated_information(scenario, 20), with_table, rtol=1e-9)
    direct = floor.information_floor(scenario, curve=True)
    assert direct.looks == expected.looks and direct.probability_curve == expected.probability_curve


def test_one_look_leaves_the_pose_rank_deficient_and_the_probability_zero():
    scenario = variant(ROD, ROD_START, warn=False)
    information = floor.accumulated_information(scenario, 3)
    S = floor.pose_information(information, 5)
    ranks = [np.linalg.matrix_rank(s / np.max(np.abs(s)), tol=1e-10) for s in S]
    assert ranks == [3, 5, 5]  # one view sees 3 of the 5 pose components
    result = floor.information_floor(scenario, curve=True)
    assert result.probability_curve[0] == 0.0 and result.probability_curve[-1] >= 0.5
    assert all(p < 0.5 for p in result.probability_curve[:-1]) and len(result.probability_curve) == result.looks


def test_noise_free_the_floor_is_2_looks_with_a_known_calibration_and_3_with_a_flat_prior():
    # Two views span the pose; with r and f unknown the first view's 3 rows also carry the two
    # calibration unknowns (the goal's views do not depend on r and f), so 6 rows for 7 unknowns.
    scenario = variant(ROD, {**ROD_START, "camera.pixel_noise": 1e-4}, warn=False)
    assert looks(scenario, **{"estimator.calibration_std": 1e-6}) == 2
    assert looks(scenario, **{"estimator.calibration_std": 1e6}) == 3
    S = floor.pose_information(
        floor.accumulated_information(variant(scenario, {"estimator.calibration_std": 1e6}), 2), 5
    )
    assert np.linalg.matrix_rank(S[1] / np.max(np.abs(S[1])), tol=1e-10) == 4


def test_the_probability_of_the_stop_rule_against_closed_forms():
    eps = POINT.stop.eps
    for sigma in (0.5 * eps, eps, 2 * eps):  # |e| of an isotropic 2-D Gaussian is Rayleigh
        expected = 1.0 - math.exp(-(eps**2) / (2 * sigma**2))
        assert floor.stop_probability(POINT, sigma**2 * np.eye(2)) == pytest.approx(expected, abs=0.015)
    # The rod: only Y uncertain (the other entries a millionth of the tolerances): P(|Y| < eps).
    eps = ROD.stop.eps
    for sigma in (0.5 * eps, eps, 3 * eps):
        covariance = np.diag([1e-12 * eps**2, sigma**2, 1e-12 * eps**2, 1e-16, 1e-16])
        expected = math.erf(eps / (sigma * math.sqrt(2.0)))
        assert floor.stop_probability(ROD, covariance) == pytest.approx(expected, abs=0.015)
    # The slopes alone: a spread of a twentieth of the angle tolerance always passes, one of 20
    # tolerances almost never.
    slope = math.tan(math.radians(ROD.stop.angle_tolerance_deg))
    assert floor.stop_probability(ROD, np.diag([1e-16] * 3 + [(0.05 * slope) ** 2] * 2)) == 1.0
    assert floor.stop_probability(ROD, np.diag([1e-16] * 3 + [(20 * slope) ** 2] * 2)) < 0.01


@pytest.mark.parametrize("scenario", [ROD, POINT], ids=["rod", "point"])
def test_the_floor_falls_weakly_with_the_noise_and_with_a_looser_tolerance(scenario):
    by_noise = [looks(scenario, **{"camera.pixel_noise": noise}) for noise in (0.25, 0.5, 1.0, 2.0, 4.0)]
    assert by_noise == sorted(by_noise) and by_noise[0] < by_noise[-1], by_noise
    by_eps = [looks(scenario, **{"stop.eps": scenario.stop.eps * factor}) for factor in (0.5, 1.0, 2.0, 4.0)]
    assert by_eps == sorted(by_eps, reverse=True) and by_eps[0] > by_eps[-1], by_eps


def test_the_rod_files_floor_is_that_of_the_issues_medians():
    # docs/MATHEMATICS.md: over random starts the medians are 4, 5, 9, 38 looks at 0.5, 1, 2, 5 px.
    assert [looks(ROD, **{"camera.pixel_noise": noise}) for noise in (0.5, 1.0, 2.0, 5.0)] == [3, 5, 9, 37]


def test_the_floor_does_not_depend_on_the_belief_of_r_and_f():
    # At the true state dh/drho = r dh/dr and dh/dphi = f dh/df, whatever r_hat and f_hat.
    scenario = variant(ROD, ROD_START, warn=False)
    believed = variant(scenario, {"calibration.r_error": -0.14, "calibration.f_error": 0.15}, warn=False)
    np.testing.assert_allclose(
        floor.accumulated_information(believed, 8), floor.accumulated_information(scenario, 8), rtol=1e-9
    )
    assert floor.information_floor(believed).looks == floor.information_floor(scenario).looks


def test_the_noise_is_the_cameras_or_else_the_estimators_and_the_output_says_which():
    noisy = floor.information_floor(variant(ROD, {"camera.pixel_noise": 2.0}, warn=False))
    assert (noisy.noise_px, noisy.noise_source) == (2.0, "camera.pixel_noise")
    silent = floor.information_floor(variant(ROD, {"camera.pixel_noise": 0.0, "estimator.pixel_noise": 2.0}))
    assert silent.noise_px == 2.0 and silent.noise_source.startswith("estimator.pixel_noise")
    assert silent.looks == noisy.looks


def test_a_floor_beyond_max_steps_is_not_reached():
    result = floor.information_floor(variant(ROD, {"camera.pixel_noise": 5.0, "stop.max_steps": 20}), curve=True)
    assert result.looks is None and result.max_looks == 20 and len(result.probability_curve) == 20
    assert max(result.probability_curve) < 0.5
    summary = result.as_dict()
    assert summary["reached"] is False and "not reached within 20 looks" in floor.describe(summary)
    # A camera that does not turn never sees the pose whole.
    assert floor.information_floor(variant(ROD, {"camera.step": 0.0, "policy.name": "static"})).looks is None


@pytest.mark.parametrize("name", ["stereo_occluded.yaml", "rod_insertion_fewest_looks.yaml"])
def test_the_floor_is_not_applicable_without_the_estimators_model_of_the_images(name):
    scenario = load_scenario(scenario_path(name))  # the stereo pair has no estimator; the cell renders
    summary = floor.floor_summary(scenario)
    assert summary["applicable"] is False and "not applicable" in floor.describe(summary)
    assert trial_floor(scenario) == ""  # a campaign's blank cell
    with pytest.raises(ValueError, match="estimator's model"):
        floor.information_floor(scenario)


def test_analyse_reports_the_floor(tmp_path, caplog):
    out = tmp_path / "analysis"
    with caplog.at_level(logging.INFO, logger="partial_servo"):
        assert main(["analyse", scenario_path("point_2d.yaml"), "--quick", "--out", str(out)]) == 0
    result = json.loads((out / "analysis.json").read_text())["information_floor"]
    expected = floor.information_floor(load_scenario(scenario_path("point_2d.yaml")), curve=True)
    assert result["applicable"] and result["looks"] == expected.looks and result["looks"] >= 2
    assert result["probability_curve"] == list(expected.probability_curve)
    assert result["noise_source"].startswith("estimator.pixel_noise")  # point_2d.yaml's camera is noise-free
    assert any(f"information floor: {expected.looks} looks" in r.getMessage() for r in caplog.records)


CAMPAIGN = """scenario: {scenario}
trials: 3
seed: 11
distributions:
  task.p0: !Uniform {{low: [-8.0, -8.0], high: [8.0, 8.0]}}
  camera.theta0: !Uniform {{low: -1.0, high: 1.0}}
variants:
  noisy: {{camera.pixel_noise: 1.0}}
  quiet: {{camera.pixel_noise: 0.25}}
"""


def test_a_campaigns_table_has_each_trials_floor_and_its_report_the_looks_over_floor(tmp_path):
    path = tmp_path / "campaign.yaml"
    path.write_text(CAMPAIGN.format(scenario=scenario_path("point_2d.yaml")))
    campaign = load_campaign(str(path))
    out = str(tmp_path / "out")
    run_campaign(campaign, out, workers=1, progress=False)
    rows, header = read_table(os.path.join(out, TABLE))
    assert header[-len(RESULTS_TABLE_TAIL) :] == RESULTS_TABLE_TAIL
    for row in rows:
        trial = variant(campaign.base, campaign.overrides(int(row["trial"]), row["variant"]), warn=False)
        assert row["status"] == "ok" and int(row["floor"]) == floor.information_floor(trial).looks
    floors = {(r["trial"], r["variant"]): int(r["floor"]) for r in rows}
    assert all(floors[(t, "quiet")] <= floors[(t, "noisy")] for t in ("0", "1", "2"))
    report = write_campaign_report(campaign, out)
    for name in ("noisy", "quiet"):
        ours = [r for r in rows if r["variant"] == name and r["converged"] == "1"]
        expected = np.median([int(r["looks"]) / int(r["floor"]) for r in ours])
        assert report["variants"][name]["looks_over_floor"] == pytest.approx(expected)
    text = open(os.path.join(out, "report.md")).read()
    assert "looks / floor" in text and f"{report['variants']['noisy']['looks_over_floor']:.3g}" in text


def test_the_report_leaves_out_the_trials_without_a_floor(tmp_path):
    path = tmp_path / "campaign.yaml"
    path.write_text(CAMPAIGN.format(scenario=scenario_path("point_2d.yaml")))
    campaign = load_campaign(str(path))
    out = tmp_path / "out"
    out.mkdir()
    header = ["trial", "variant", *campaign.distributions, "status", "converged", "looks", "error", "floor"]
    outcomes = [("1", "12", "4"), ("1", "30", ""), ("0", "", "5")]  # a blank floor: unreachable
    with open(out / TABLE, "w", newline="") as stream:
        writer = csv.DictWriter(stream, header, restval="")
        writer.writeheader()
        for trial, (converged, looks_, floor_) in enumerate(outcomes):
            for name in ("noisy", "quiet"):
                writer.writerow(
                    {"trial": trial, "variant": name, "status": "ok", "converged": converged, "looks": looks_}
                    | {"floor": floor_ if name == "noisy" else ""}
                )
    report = campaign_report(campaign, str(out))
    noisy, quiet = report["variants"]["noisy"], report["variants"]["quiet"]
    assert noisy["looks_over_floor"] == 3.0 and noisy["floor_median"] == 4.5  # 12 / 4; floors 4 and 5
    assert quiet["looks_over_floor"] is None and quiet["floor_median"] is None
