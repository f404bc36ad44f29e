"""Episode checks on the real Office scenario (env + oracle source, no runner).

One route prefix of 300 steps (30 s: the corridor and the south-west room), N = 200,
oracle bearings with the front-end's centre-column sigma, filter odometry noise set
from the scenario as the runner does. Bounds are set from measurements (seeds 0-5,
stated at each assertion) with a margin; the test runs seed 0.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

import envs  # noqa: E402,F401  (registers the BearingSlam ids)
from filter.config import FilterConfig  # noqa: E402
from filter.particle_filter import ParticleFilter  # noqa: E402
from filter.vision import FrontEndConfig  # noqa: E402
from scenarios.route import RouteController  # noqa: E402
from scenarios.schema import builtin_scenario  # noqa: E402
from scenarios.sources import OracleSource  # noqa: E402

STEPS = 300
N_PARTICLES = 200


def _episode(make, seed: int) -> dict:
    scenario = builtin_scenario("Office")
    env = gym.make("BearingSlam/Custom-v0", scenario=scenario, disable_env_checker=True)
    try:
        base = env.unwrapped
        camera = base.camera
        noise = scenario.noise
        config = dataclasses.replace(
            make(n_particles=N_PARTICLES),
            speed_noise_frac=noise.speed_prop,
            speed_noise_mps=noise.speed_mps,
            turn_noise_frac=noise.turn_prop,
            turn_noise_radps=noise.turn_radps,
        )
        pf = ParticleFilter(config, camera, np.random.default_rng(seed))
        frontend = FrontEndConfig()
        sigma = float(camera.bearing_sigma(camera.cx_px, frontend.column_sigma_px))
        source = OracleSource(camera, sigma, np.random.default_rng(seed + 100), frontend.template_width_px)
        controller = RouteController(scenario)
        obs, info = env.reset(seed=seed)
        start = np.asarray(info["pose"], dtype=np.float64)
        pf.update(source.measure(obs["strip"], info).detections)
        seen: set[int] = set()
        for _ in range(STEPS):
            obs, _, terminated, truncated, info = env.step(controller.action(np.asarray(info["pose"], dtype=np.float64)))
            pf.predict(np.asarray(obs["odometry"], dtype=np.float64), float(base.dt_s))
            pf.update(source.measure(obs["strip"], info).detections)
            seen.update(int(i) for i in info["visible_ids"])
            assert not (terminated or truncated)
        c, s = np.cos(start[2]), np.sin(start[2])
        rot = np.array([[c, -s], [s, c]])
        est = pf.estimate()
        landmarks_world = est.landmark_means @ rot.T + start[:2]
        ids = np.asarray(base.landmark_ids)
        truth = np.asarray(base.landmark_positions)[np.isin(ids, sorted(seen))]
        dist = np.linalg.norm(landmarks_world[:, None] - truth[None], axis=2)
        return {
            "position_error_m": float(np.hypot(*(rot @ est.pose_mean[:2] + start[:2] - info["pose"][:2]))),
            "rmse_per_true_m": float(np.sqrt(np.mean(dist.min(axis=0) ** 2))),
            "rmse_per_estimate_m": float(np.sqrt(np.mean(dist.min(axis=1) ** 2))),
            "diversity": float(np.nanmean(pf.diagnostics()["landmark_diversity"][-100:])),
            "n_landmarks": int(est.landmark_ids.size),
            "n_seen": int(truth.shape[0]),
        }
    finally:
        env.close()


@pytest.fixture(scope="module")
def office():
    return {"standard": _episode(FilterConfig.standard, 0), "modified": _episode(FilterConfig.modified, 0)}


def test_standard_diversity_collapses_where_modified_keeps_some(office):
    # Measured mean landmark diversity over the last 100 steps, seeds 0-5:
    # standard 0.010-0.012, modified 0.030-0.035.
    assert office["standard"]["diversity"] < 0.02
    assert office["modified"]["diversity"] > 2.0 * office["standard"]["diversity"]


def test_modified_tracks_the_pose_and_maps_the_office(office):
    mod = office["modified"]
    # Measured, seeds 0-5: final position error 0.06-0.28 m.
    assert mod["position_error_m"] < 0.6
    # Measured, seeds 0-5: best estimate per seen true landmark 1.03-1.96 m RMSE;
    # nearest true landmark per estimate 1.13-1.65 m RMSE (the standard PF: 0.86-1.49 and
    # 0.74-0.85 m, with three times as many landmarks).
    assert mod["rmse_per_true_m"] < 2.5
    assert mod["rmse_per_estimate_m"] < 2.0
    # Map management keeps about one landmark per seen landmark (measured 54-67 for 59
    # seen); the standard PF, without it, accumulates duplicates (measured 175-195).
    assert mod["n_landmarks"] < 1.5 * mod["n_seen"]
    assert office["standard"]["n_landmarks"] > 2 * mod["n_seen"]
