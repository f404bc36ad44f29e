"""Scoring, plot and compare rules other tests leave open (mutation review, round 5):
the final landmark diversity is that of the last step that has landmarks, not the
lowest; a rolling mean of an even window averages exactly that many steps; three
filters still draw every seed; the smoother gets each odometry noise of its scenario in
its own field. Scripted logs and synthetic curves only: no episode runs."""

from __future__ import annotations

import numpy as np
import pytest

from scenarios import plots
from scenarios.compare import smoother_config_for
from scenarios.schema import builtin_scenario
from scenarios.scoring import score_from_log
from tests.test_plots import _capture_figures
from tests.test_scoring import _log


def test_the_final_landmark_diversity_is_the_last_steps_with_landmarks_not_the_lowest() -> None:
    # landmark_diversity_final: "the same at the last step that has landmarks". The
    # scripted log of test_scoring falls step by step, so its last value is also its
    # lowest; here diversity dips, recovers, and the last row has no landmark (NaN).
    log = _log(diag_landmark_diversity=np.array([np.nan, 0.5, 0.2, 0.4, np.nan]))
    r = score_from_log(log)
    assert r["landmark_diversity_final"] == pytest.approx(0.4)
    assert r["landmark_diversity_mean"] == pytest.approx((0.5 + 0.2 + 0.4) / 3)


# ------------------------------------------------------------------ plots


def test_a_rolling_mean_of_an_even_window_averages_exactly_that_many_steps() -> None:
    # The time series' ESS/N curve is a rolling mean of ESS_SMOOTHING_S / dt_s steps: 10
    # at the built-in dt_s = 0.1, an even window. Inside the curve each value averages
    # exactly `window` steps, so an impulse spreads over `window` values of 1 / window
    # (centred as far as an even window can be: one step more ahead than behind).
    impulse = np.zeros(40)
    impulse[20] = 1.0
    for window in (2, 4, 10):
        out = plots.rolling_mean(impulse, window)
        np.testing.assert_allclose(out[out > 0], np.full(window, 1.0 / window), rtol=1e-12)
        assert np.flatnonzero(out).tolist() == list(range(20 - window // 2, 20 + (window - 1) // 2 + 1))


def test_three_filters_still_draw_every_seed_and_four_draw_bands(tmp_path, monkeypatch) -> None:
    # plot_time_series: "with up to SERIES_SEED_LINES_MAX (3) filters every seed is also a
    # thin line; with more, a light band". Exactly 3 filters of 2 seeds: per panel 3 x
    # (2 seed lines + 1 mean) lines and no band; 4 filters: 4 mean lines and 4 bands.
    assert plots.SERIES_SEED_LINES_MAX == 3
    figures = _capture_figures(monkeypatch)
    rng = np.random.default_rng(5)

    def episode(seed):
        return plots.EpisodeSeries(seed, rng.random(20), rng.random(20), rng.random(20), rng.random(20), rng.random(20))

    three = {f"f{i}": [episode(0), episode(1)] for i in range(3)}
    plots.plot_time_series(tmp_path / "three.png", three, title="three", dt_s=0.1)
    assert all(len(ax.lines) == 9 and len(ax.collections) == 0 for ax in figures[-1].axes[:5])
    four = {**three, "f3": [episode(0), episode(1)]}
    plots.plot_time_series(tmp_path / "four.png", four, title="four", dt_s=0.1)
    assert all(len(ax.lines) == 4 and len(ax.collections) == 4 for ax in figures[-1].axes[:5])


# ------------------------------------------------------------------ compare


def test_the_smoother_gets_each_odometry_noise_of_its_scenario_in_its_own_field() -> None:
    # smoother_config_for: the smoother is given the scenario's odometry noise "as the
    # filters get it": speed_prop -> speed_noise_frac, speed_mps -> speed_noise_mps,
    # turn_prop -> turn_noise_frac, turn_radps -> turn_noise_radps. Office has the same
    # noise on speed and turn (0.05 and 0.005 each), so four distinct values are set here.
    office = builtin_scenario("Office")
    noise = office.noise.model_copy(update={"speed_prop": 0.03, "speed_mps": 0.004, "turn_prop": 0.07, "turn_radps": 0.011})
    config = smoother_config_for(office.model_copy(update={"noise": noise}))
    assert (config.speed_noise_frac, config.speed_noise_mps, config.turn_noise_frac, config.turn_noise_radps) == (
        0.03, 0.004, 0.07, 0.011)
