"""A small self-made bearing-only world for the filter tests (no env needed).

Landmarks on a ring, the robot on a circle inside it (the paper's eq. 2 for the truth),
true bearings plus Gaussian noise, ``Detections`` built directly with per-landmark
textured templates (so appearance matching has something to match).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator

import numpy as np

from envs.camera import CameraModel, wrap_angle
from filter.config import FilterConfig
from filter.measurements import Detections
from filter.particle_filter import ParticleFilter

CAMERA = CameraModel(width_px=320, height_px=16, max_range_m=10.0)
TEMPLATE_W = 9
SIGMA = 0.003  # the bearing sigma (rad) of the one-frame tests' detections


@dataclass(frozen=True)
class Frame:
    odometry: np.ndarray  # (2,) measured (v, omega)
    dt_s: float
    detections: Detections
    pose: np.ndarray  # (3,) true pose
    visible: np.ndarray  # (K,) true landmark indices of the detections


def ring_landmarks(n: int = 10, radius_m: float = 5.0, seed: int = 7) -> np.ndarray:
    """``(n, 2)`` landmarks near a ring of ``radius_m`` centred on the robot's circle."""
    rng = np.random.default_rng(seed)
    a = np.linspace(0.0, 2 * np.pi, n, endpoint=False) + rng.uniform(-0.2, 0.2, n)
    r = radius_m + rng.uniform(-1.5, 1.5, n)
    return np.stack([r * np.cos(a), 2.0 + r * np.sin(a)], axis=1)


def textures(n: int, seed: int = 11) -> np.ndarray:
    """``(n, H, T)`` float32 distinct random templates, gray levels."""
    rng = np.random.default_rng(seed)
    return rng.uniform(20.0, 235.0, size=(n, CAMERA.height_px, TEMPLATE_W)).astype(np.float32)


def detections_at(bearings: np.ndarray, sigma: float, templates: np.ndarray) -> Detections:
    """``Detections`` of the given bearings with constant sigma and the given templates."""
    b = wrap_angle(np.asarray(bearings, dtype=np.float64))
    k = b.size
    return Detections(
        bearing_rad=b,
        sigma_rad=np.full(k, sigma),
        column_px=CAMERA.bearing_to_column(b),
        contrast=np.full(k, 50.0),
        polarity=np.ones(k, dtype=np.int8),
        templates=np.asarray(templates, dtype=np.float32).reshape(k, CAMERA.height_px, TEMPLATE_W),
    )


def filter_with_landmarks(
    config: FilterConfig, bearings: list[np.ndarray], templates: np.ndarray | None = None, pair: bool = False
) -> ParticleFilter:
    """A filter (particles at the origin) holding landmarks ``0 .. W-1`` 5 m away, particle
    ``n`` of landmark ``w`` at bearing ``bearings[w][n]``, capital 3, stored ``templates``
    ``(W, H, T)`` when the filter keeps templates; with ``pair``, landmarks 0 and 1 are a
    near/far pair."""
    pf = ParticleFilter(config, CAMERA, np.random.default_rng(0))
    st = pf._state
    slots = st.allocate(len(bearings))
    st.activate(slots, np.arange(len(bearings)))
    for s, b in zip(slots, bearings):
        st.lm[s] = 5.0 * np.exp(1j * b)
    st.capital[slots] = 3
    pf._next_id = len(bearings)  # the landmarks the filter creates get the ids that follow
    if pair:
        st.partner[slots[:2]] = [1, 0]
    if st.templates is not None and templates is not None:
        st.templates[slots] = templates
    return pf


def template_at_quality(template: np.ndarray, rho: float, rng: np.random.Generator) -> np.ndarray:
    """A template whose correlation with ``template`` is about ``rho`` (same mean and
    spread), so that its UIQI against it is about ``rho``."""
    noise = rng.normal(0.0, 1.0, template.shape)
    noise = (noise - noise.mean()) / noise.std() * template.std()
    return rho * (template - template.mean()) + np.sqrt(1.0 - rho**2) * noise + template.mean()


def true_bearings(pose: np.ndarray, landmarks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    d = landmarks - pose[:2]
    return wrap_angle(np.arctan2(d[:, 1], d[:, 0]) - pose[2]), np.hypot(d[:, 0], d[:, 1])


def circle_run(
    landmarks: np.ndarray,
    steps: int,
    seed: int = 3,
    v_mps: float = 0.5,
    omega_radps: float = 0.25,
    dt_s: float = 0.1,
    sigma_rad: float = 0.005,
    odo_sigma: float = 0.02,
) -> Iterator[Frame]:
    """Frames of a robot driving a circle (radius ``v / omega``) from the origin."""
    rng = np.random.default_rng(seed)
    tex = textures(len(landmarks))
    pose = np.zeros(3)
    for _ in range(steps):
        phi = pose[2] + omega_radps * dt_s
        pose = np.array([pose[0] + v_mps * dt_s * np.cos(phi), pose[1] + v_mps * dt_s * np.sin(phi), wrap_angle(phi)])
        odo = np.array([v_mps, omega_radps]) + odo_sigma * rng.standard_normal(2)
        b, r = true_bearings(pose, landmarks)
        vis = np.flatnonzero(CAMERA.in_view(b) & (r <= CAMERA.max_range_m))
        noisy = b[vis] + sigma_rad * rng.standard_normal(vis.size)
        tmpl = tex[vis] + rng.normal(0.0, 4.0, size=tex[vis].shape)
        yield Frame(odo, dt_s, detections_at(noisy, sigma_rad, tmpl), pose, vis)


def first_detection(d: Detections) -> Detections:
    """The frame's first detection alone."""
    one = slice(0, 1)
    return Detections(d.bearing_rad[one], d.sigma_rad[one], d.column_px[one], d.contrast[one], d.polarity[one],
                      d.templates[one], d.frame_quality)


def outcomes_along_circle(
    config: FilterConfig, steps: int = 60, one_per_frame: bool = False
) -> tuple[list, ParticleFilter]:
    """Drive a filter along ``circle_run``; the updates' outcomes and the filter."""
    pf = ParticleFilter(config, CAMERA, np.random.default_rng(5))
    out = []
    for fr in circle_run(ring_landmarks(), steps):
        pf.predict(fr.odometry, fr.dt_s)
        det = first_detection(fr.detections) if one_per_frame and len(fr.detections) else fr.detections
        res = pf.update(det)
        out.append((res.associations.tolist(), res.quality.tolist(), res.created_ids.tolist(),
                    res.deleted_ids.tolist(), None if res.ancestors is None else res.ancestors.tolist()))
    return out, pf


def assert_same_filters(a: ParticleFilter, b: ParticleFilter) -> None:
    """Assert that two filters are in the same state: estimates, particles, weights,
    diversity, diagnostics and random generator."""
    ea, eb = a.estimate(), b.estimate()
    assert np.array_equal(ea.landmark_ids, eb.landmark_ids)
    assert np.array_equal(ea.pose_mean, eb.pose_mean)
    assert np.array_equal(a._state.pose, b._state.pose)
    assert np.array_equal(a._state.log_weights, b._state.log_weights)
    assert np.array_equal(a.landmark_diversity(), b.landmark_diversity())
    # The same random draws: the generators are in the same state.
    assert a._rng.bit_generator.state == b._rng.bit_generator.state
    for key, value in a.diagnostics().items():
        assert np.array_equal(value, b.diagnostics()[key], equal_nan=True), key


def cli_run_calls(monkeypatch, out_dir, method: str, override: str, max_steps: int) -> tuple[dict, int]:
    """Run one small Office episode of the standard PF through the CLI (one process) with
    ``--set override``, counting the calls of ``ParticleFilter.<method>``: the episode's
    record and the count (how a test sees that a switch reached the filter)."""
    import json

    from scenarios.cli import main

    calls = []
    original = getattr(ParticleFilter, method)

    def counting(self, *args, **kwargs):
        calls.append(1)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(ParticleFilter, method, counting)
    argv = ["run", "--scenarios", "Office", "--filters", "standard", "--seeds", "1", "--particles", "50",
            "--max-steps", str(max_steps), "--jobs", "1", "--no-progress", "--out", str(out_dir), "--set", override]
    assert main(argv) == 0
    (row,) = [json.loads(line) for line in (out_dir / "episodes.jsonl").read_text().splitlines()]
    return row, len(calls)
