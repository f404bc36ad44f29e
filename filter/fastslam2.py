"""FastSLAM 2.0 for bearing-only landmarks (Montemerlo, Thrun, Koller, Wegbreit 2003).

A Rao-Blackwellised reference estimator beside the joint-state particle filters: each
particle carries a robot pose and, per landmark, a 2-D EKF. It meets
``filter.interface.SlamFilter`` and records the same diagnostics (``filter.collectors``).

Frames and units: the filter frame is the robot's start pose (paper eq. 1, the robot
starts at ``[0, 0, 0]``); metres, radians; bearings robot-frame, positive left.

State (arrays, no per-particle objects; ``N`` particles, ``M`` landmark slots that grow
by doubling):
    ``pose (N, 3)``; per landmark and particle an inverse-depth EKF: ``anchor (N, M, 2)``
    (where that particle was when it first saw the landmark), ``lm_mean (N, M, 2)`` =
    ``[theta, rho]`` (world direction of the ray, inverse distance along it [1/m]) and
    ``lm_cov (N, M, 2, 2)``; ``active (M,)``, ``ids (M,)``, ``score (M,)`` (hit count),
    ``confirmed (M,)``, templates ``(M, H, T)``; ``log_weights (N,)``.

Undelayed bearing-only initialisation -- *inverse depth* (Civera, Davison, Montiel 2008,
in 2-D and per particle): a new landmark starts, in each particle, on that particle's
measured ray with ``theta = phi + bearing`` (std the bearing's sigma) and one Gaussian in
inverse depth, ``rho ~ N(rho_0, sigma_rho^2)`` with ``rho_0 +- 2 sigma_rho`` spanning
``[1 / init_range_max_m, 1 / init_range_min_m]``. A bearing is nearly linear in ``rho``,
so the EKF stays consistent from the first frame while the depth is unknown (a Cartesian
Gaussian along the ray does not: on this project's Office route it gave a biased,
overconfident map that dragged the pose). The anchor is exact within a particle: FastSLAM
conditions each landmark on its particle's path. Landmarks are used for localisation
from their first re-observation; ``localise_depth_ratio`` can hold back those whose
relative depth std ``sigma_rho / rho`` is still larger from the proposal (per particle),
``delay_depth_ratio`` from the proposal and the weights (per landmark, until its depth is
known: delayed use).

One step:
1. ``predict``: paper eq. 2 (translation along the *new* heading) with speed and
   turn-rate noise, std ``frac * |value| + const`` (``filter.motion.propagate``); each
   particle also keeps its linearised Gaussian prior ``N(x_hat, P)`` (control noise
   through the Jacobian plus a small pose jitter that keeps ``P`` full rank).
2. ``update``:
   a. association, shared by all particles: nearest neighbour with hysteresis gates
      (``gate_accept`` = 3.8, ``gate_new`` = 10.8) and the appearance gate on
      ``eta = nu^2 / sigma^2`` with ``sigma^2`` the innovation variance of the particle
      mixture (bearing noise + mean per-particle predicted variance ``H_m Sigma_m H_m^T
      + H_x P H_x^T``, landmark EKF and motion prior, + spread of the predicted bearing
      over particles), among the landmarks predicted in view; one-to-one per
      frame, the most likely pairs (smallest ``eta + log sigma^2``) first. With
      ``association="known"`` the source's true ids decide instead (a baseline).
   b. FastSLAM 2.0 proposal: the associated bearings are folded one after another into
      each particle's pose Gaussian (an EKF update of ``N(x_hat, P)`` with innovation
      variance ``R + H_m Sigma_m H_m^T + H_x P H_x^T``, each bearing linearised at the
      pose mean the bearings before it left); the pose is then *sampled* from that
      measurement-informed Gaussian. The importance weight is the product of the
      sequential predictive densities ``N(nu_k; 0, S_k)`` (log space): the first at the
      predicted pose ``x_hat``, as the textbook's; for one bearing both are exactly
      Probabilistic Robotics' Table 13.3, for several they equal its stacked form
      (``Sigma = [G^T Q^-1 G + P^-1]^-1``, one ``N(z; z_hat(x_hat), G P G^T + Q)``) up to
      the relinearisation, which is second order in the pose's spread.
   c. each associated landmark's EKF is updated from the sampled pose.
   d. undelayed initialisation of the new landmarks.
   e. map management by hit count (optional).
   f. resampling (``filter.resampling``; systematic by default) when ESS / N falls below
      ``resample_threshold``.

Appearance: like the particle filters' gate, a bearing-accepted pairing is rejected when
the UIQI of the landmark's stored template (from the detection that created it) against
the detection's is below ``appearance_threshold``; ``UpdateResult.quality`` reports the
accepted pairing's ``Q`` (1 where none). ``Q`` does not temper the weights (no ``w^Q``).

Map management ("hit_count"): a landmark starts with ``hit_initial`` points, gains one
when associated, loses one when predicted in view (inside the field of view and the
camera's range, from the mean estimate) but not associated; it is deleted at 0 points
unless it has once reached ``hit_confirm`` points (then it is confirmed and kept, so
occlusion -- which the filter cannot predict -- never deletes a mapped landmark).

Estimates: a landmark's Cartesian point per particle is ``anchor + (cos theta, sin
theta) / rho`` with covariance by first-order propagation (``rho`` clamped to
``1 / (100 * camera.max_range_m)``); the map estimate moment-matches the particles' points.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from envs.camera import CameraModel, wrap_angle
from filter.association import assign_known
from filter.collectors import Collector, StepRecord, collectors_with, summary, unique_ancestor_ratio
from filter.config import (
    MAX_NOISE_STD,
    MAX_SIGMA_SCALE,
    check_field_types,
    check_resampling,
    replace_with_overrides,
    require,
)
from filter.ekf_landmarks import (
    ekf_bearing_update,
    gaussian_log_pdf,
    inverse_depth_bearing,
    inverse_depth_point,
    inverse_depth_to_point,
    quad_form,
)
from filter.interface import (
    AMBIGUOUS,
    APPEARANCE_REJECTED,
    NEW_LANDMARK,
    MapEstimate,
    ParticleSnapshot,
    UpdateResult,
    check_filter_arguments,
    check_true_ids,
)
from filter.measurements import Detections, check_in_field_of_view
from filter.motion import OdometryNoise, check_odometry, propagate
from filter.resampling import effective_sample_size, normalise_log_weights, shift_log_weights, trusted_resampler
from filter.vision.quality import uiqi_pairs

_MAP_MANAGEMENT = ("none", "hit_count")
_ASSOCIATION = ("own", "known")


@dataclass(frozen=True)
class FastSlam2Config:
    """Settings of ``FastSlam2``. Frozen; change with ``dataclasses.replace`` or
    ``with_overrides``.

    Attributes:
        n_particles: number of particles ``N``.
        speed_noise_frac, speed_noise_mps: speed noise std ``frac * |v| + const`` (m/s).
        turn_noise_frac, turn_noise_radps: turn-rate noise std ``frac * |omega| + const``
            (rad/s).
        pose_jitter_m, pose_jitter_rad: additive per-step pose noise std; keeps the
            proposal covariance full rank (a unicycle cannot move sideways). These and
            the four noise fields lie in ``[0, MAX_NOISE_STD]``.
        bearing_sigma_scale: factor in (0, ``filter.config.MAX_SIGMA_SCALE``] on each
            detection's ``sigma_rad`` (>= 1 inflates).
        association: ``"own"`` (the gates below) or ``"known"``: a research baseline, as
            the particle filters' ``association="known"`` (``association.assign_known``):
            the source's true ids decide, ``update``'s ``true_ids``; ``particle_gate``
            still holds outliers back in each particle.
        gate_accept: ``gamma1``, ``eta`` below it associates (95 %, 1 dof: 3.8).
        gate_new: ``gamma2``, ``eta`` above it for every landmark starts a new one
            (99.9 %: 10.8). In between: ambiguous, used for nothing.
        appearance_gate: reject a bearing-accepted pairing whose image quality ``Q``
            (Wang-Bovik UIQI of the landmark's template, stored at creation, against the
            detection's) is below ``appearance_threshold`` -- the particle filters' rule.
        appearance_threshold: in [0, 1].
        template_width_px: template width ``T`` of the detections (the front-end's
            ``FrontEndConfig.template_width_px``); used when the gate is on.
        init_range_min_m, init_range_max_m: a new landmark's inverse depth starts as
            ``N(rho_0, sigma_rho^2)`` with ``rho_0 -+ 2 sigma_rho`` at ``1 / init_range_max_m``
            and ``1 / init_range_min_m``.
        localise_depth_ratio: a landmark moves the pose (the proposal) only in
            particles where its ``sigma_rho / |rho|`` is below this (``inf``: always);
            where held back, its bearing still weighs the particle, at the sampled pose.
        delay_depth_ratio: a landmark takes part in neither the proposal nor the weights
            until its depth is known: the particle-weighted mean of ``sigma_rho / |rho|``
            below this (``inf``: from its first re-observation, undelayed). Until then
            its bearings only update its own EKFs, from poses that odometry and the
            landmarks already known give, and in every particle alike, so all particles
            are weighed on the same bearings. Undelayed, the inverse-depth prior (mean
            range ~1 m with the default ranges, most landmarks 3-10 m away) drags the
            pose. Measured with 0.3 (scenarios/RESULTS.md, "Odometry noise"): on the built-in worlds
            with 4x their odometry noise the position RMSE fell from 1.77 to 1.22 m;
            with their own noise it is level (0.232 -> 0.204 m, -0.028 +- 0.053).
        particle_gate: in one particle, a bearing whose ``nu^2 / S`` exceeds this (16: 4
            sigma) is an outlier of that particle's map: it updates neither the pose nor
            the landmark there, and weighs the particle by the density at the gate.
        map_management: ``"none"`` or ``"hit_count"`` (see the module docstring).
        hit_initial, hit_confirm: hit-count points at creation and for confirmation.
        visibility_margin_px: a landmark counts as predicted in view only this far
            inside the image borders (its miss is not charged near the border).
        resampling: ``"systematic"``, ``"multinomial"``, ``"stratified"``, ``"residual"``,
            or ``module:function``, a resampler of your own (as ``FilterConfig``'s).
        resample_threshold: resample when ESS / N is below this (1.0 = every update).
            Measured: 0.2 instead of 0.5 raised the position RMSE on 4 of the 5 built-in
            scenarios (front-end, N = 200, 10 seeds each), e.g. Corridor 0.28 -> 0.37 m.
        initial_capacity: landmark slots allocated at start (doubled when full).
    """

    n_particles: int = 100
    speed_noise_frac: float = 0.05
    speed_noise_mps: float = 0.01
    turn_noise_frac: float = 0.05
    turn_noise_radps: float = 0.02
    pose_jitter_m: float = 1e-3
    pose_jitter_rad: float = 1e-3
    bearing_sigma_scale: float = 1.0
    association: str = "own"
    gate_accept: float = 3.8
    gate_new: float = 10.8
    appearance_gate: bool = True
    appearance_threshold: float = 0.3
    template_width_px: int = 9
    init_range_min_m: float = 0.5
    init_range_max_m: float = 10.0
    localise_depth_ratio: float = float("inf")
    delay_depth_ratio: float = float("inf")
    particle_gate: float = 16.0
    map_management: str = "hit_count"
    hit_initial: int = 2
    hit_confirm: int = 6
    visibility_margin_px: float = 4.0
    resampling: str = "systematic"
    resample_threshold: float = 0.5
    initial_capacity: int = 16

    def __post_init__(self) -> None:
        def check(name: str, ok: bool, rule: str) -> None:
            require(self, name, ok, rule)

        check_field_types(self, finite_floats=False)
        check("n_particles", self.n_particles >= 1, "an integer >= 1")
        for name in (
            "speed_noise_frac",
            "speed_noise_mps",
            "turn_noise_frac",
            "turn_noise_radps",
            "pose_jitter_m",
            "pose_jitter_rad",
        ):
            value = getattr(self, name)
            check(name, bool(0.0 <= value <= MAX_NOISE_STD), f"in [0, {MAX_NOISE_STD:g}]")
        check("particle_gate", self.particle_gate > 0.0, "> 0")
        check("localise_depth_ratio", self.localise_depth_ratio > 0.0, "> 0")
        check("delay_depth_ratio", self.delay_depth_ratio > 0.0, "> 0")
        check("bearing_sigma_scale", 0.0 < self.bearing_sigma_scale <= MAX_SIGMA_SCALE, f"in (0, {MAX_SIGMA_SCALE:g}]")
        check("init_range_min_m", bool(np.isfinite(self.init_range_min_m) and self.init_range_min_m > 0.0), "finite and > 0")
        check("init_range_max_m", self.init_range_max_m > self.init_range_min_m,
              f"> init_range_min_m = {self.init_range_min_m!r}")
        check("gate_accept", 0.0 < self.gate_accept <= self.gate_new, f"in (0, gate_new = {self.gate_new!r}]")
        check("appearance_threshold", 0.0 <= self.appearance_threshold <= 1.0, "in [0, 1]")
        check("template_width_px", self.template_width_px >= 1, "an integer >= 1")
        check("map_management", self.map_management in _MAP_MANAGEMENT, f"one of {_MAP_MANAGEMENT}")
        check("association", self.association in _ASSOCIATION, f"one of {_ASSOCIATION}")
        check("hit_initial", 1 <= self.hit_initial < self.hit_confirm, f"in [1, hit_confirm = {self.hit_confirm!r})")
        check("visibility_margin_px", bool(np.isfinite(self.visibility_margin_px) and self.visibility_margin_px >= 0), "finite and >= 0")
        check_resampling(self)
        check("resample_threshold", 0.0 <= self.resample_threshold <= 1.0, "in [0, 1]")
        check("initial_capacity", self.initial_capacity >= 1, "an integer >= 1")

    def with_overrides(self, overrides: Mapping[str, Any]) -> "FastSlam2Config":
        """A copy with fields replaced; string values (``"n_particles=500"`` style CLI
        input) are parsed to the field's type. Unknown fields raise ``ValueError``."""
        return replace_with_overrides(self, overrides)


def _distinct_ratio(values: np.ndarray) -> np.ndarray:
    """Per landmark, distinct particle values / N, for ``values (N, L, 2)`` -> ``(L,)``."""
    n = values.shape[0]
    if values.shape[1] == 0:
        return np.zeros(0)
    keys = np.sort(values[..., 0] + 1j * values[..., 1], axis=0)
    return (1 + np.count_nonzero(np.diff(keys, axis=0) != 0, axis=0)) / n


class FastSlam2:
    """FastSLAM 2.0 with bearing-only inverse-depth landmarks; see the module docstring.

    Args:
        config: the settings.
        camera: the camera model (field of view and range for association and map
            management, strip height for templates).
        rng: the only source of randomness.
        collectors: diagnostics of your own beside the default ones, each a fresh
            ``filter.collectors.Collector`` (``collectors_with``).
    """

    def __init__(self, config: FastSlam2Config, camera: CameraModel, rng: np.random.Generator,
                 collectors: Sequence[Collector] = ()) -> None:
        check_filter_arguments(config, FastSlam2Config, camera, rng)
        self.config = config
        self.camera = camera
        self._rng = rng
        self._resampler = trusted_resampler(config.resampling)
        self._noise = OdometryNoise.of(config)
        n, m = int(config.n_particles), int(config.initial_capacity)
        self._n = n
        self.pose = np.zeros((n, 3))
        self.anchor = np.zeros((n, m, 2))
        self.lm_mean = np.zeros((n, m, 2))
        self.lm_cov = np.zeros((n, m, 2, 2))
        self.active = np.zeros(m, dtype=bool)
        self.ids = np.full(m, -1, dtype=np.int64)
        self.score = np.zeros(m, dtype=np.int64)
        self.confirmed = np.zeros(m, dtype=bool)
        self.true_id = np.full(m, -1, dtype=np.int64)  # under known association, else -1
        template_shape = (camera.height_px, config.template_width_px) if config.appearance_gate else (0, 0)
        self._templates = np.zeros((m,) + template_shape, dtype=np.float32)
        self.log_weights = np.full(n, -np.log(n))
        self._next_id = 0
        near, far = 1.0 / config.init_range_min_m, 1.0 / config.init_range_max_m
        self._rho0, self._sigma_rho = 0.5 * (near + far), 0.25 * (near - far)
        self._min_rho = 1.0 / (100.0 * camera.max_range_m)
        # The linearised motion prior N(x_hat, P) of the pending step (None: no predict
        # since the last update, so the pose is not uncertain beyond the particles).
        self._prior_mean: np.ndarray | None = None
        self._prior_cov: np.ndarray | None = None
        self._collectors = collectors_with(collectors)

    # ------------------------------------------------------------------ predict
    def predict(self, odometry: np.ndarray, dt_s: float) -> None:
        """Propagate every particle by paper eq. 2 with sampled control noise.

        Args:
            odometry: ``(2,)`` measured ``(v [m/s], omega [rad/s])``.
            dt_s: time step, seconds, > 0.

        Raises:
            ValueError: as ``ParticleFilter.predict`` (``filter.motion.check_odometry``).
        """
        v, om, dt = check_odometry(odometry, dt_s)
        cfg = self.config
        sv = cfg.speed_noise_frac * abs(v) + cfg.speed_noise_mps
        so = cfg.turn_noise_frac * abs(om) + cfg.turn_noise_radps
        # Linearised Gaussian prior about the noise-free motion of each particle; after
        # two predicts without an update, the pending prior is propagated on.
        base = self.pose if self._prior_mean is None else self._prior_mean
        heading = wrap_angle(base[:, 2] + om * dt)
        c, s = np.cos(heading), np.sin(heading)
        mean = np.stack([base[:, 0] + v * dt * c, base[:, 1] + v * dt * s, heading], axis=1)
        g = np.zeros((self._n, 3, 2))
        g[:, 0, 0], g[:, 1, 0] = dt * c, dt * s
        g[:, 0, 1], g[:, 1, 1], g[:, 2, 1] = -v * dt * dt * s, v * dt * dt * c, dt
        cov = (g * np.array([sv * sv, so * so])) @ np.swapaxes(g, 1, 2)
        jitter = np.array([cfg.pose_jitter_m**2, cfg.pose_jitter_m**2, cfg.pose_jitter_rad**2])
        cov[:, [0, 1, 2], [0, 1, 2]] += jitter
        if self._prior_cov is not None:
            f = np.broadcast_to(np.eye(3), (self._n, 3, 3)).copy()
            f[:, 0, 2], f[:, 1, 2] = -v * dt * s, v * dt * c
            cov += f @ self._prior_cov @ np.swapaxes(f, 1, 2)
        self._prior_mean, self._prior_cov = mean, cov
        # A draw from the nonlinear model: the pose if no bearing refines the proposal.
        propagate(self.pose, v, om, dt, self._noise, self._rng)
        self.pose += self._rng.standard_normal((self._n, 3)) * np.sqrt(jitter)
        self.pose[:, 2] = wrap_angle(self.pose[:, 2])

    # ------------------------------------------------------------------ update
    def update(self, detections: Detections, true_ids: np.ndarray | None = None) -> UpdateResult:
        """Associate, sample the proposal, update the EKFs, add/delete landmarks, resample.

        ``true_ids``: ``(K,)`` integer env landmark behind each detection (-1 for none);
        required with ``association="known"``, ignored otherwise.

        Raises:
            TypeError: ``detections`` is not a ``Detections``.
            ValueError: a bearing outside the camera's field of view
                (``measurements.check_in_field_of_view``); the templates' ``(H, T)``
                differ from ``(camera.height_px, config.template_width_px)`` with the
                appearance gate on; ``true_ids`` missing, not ``(K,)`` integers or below
                -1 under known association.
        """
        if not isinstance(detections, Detections):
            raise TypeError(f"detections must be a Detections, got {type(detections).__name__}")
        k = len(detections)
        known = check_true_ids(true_ids, k) if self.config.association == "known" else None
        if self.config.appearance_gate and k and detections.templates.shape[1:] != self._templates.shape[1:]:
            raise ValueError(
                f"detection templates have (H, T) = {detections.templates.shape[1:]}, expected "
                f"{self._templates.shape[1:]} (camera.height_px, FastSlam2Config.template_width_px)"
            )
        z = np.asarray(detections.bearing_rad, dtype=np.float64)
        check_in_field_of_view(z, np.asarray(detections.sigma_rad, dtype=np.float64), self.camera)
        r_var = (np.asarray(detections.sigma_rad, dtype=np.float64) * self.config.bearing_sigma_scale) ** 2
        prior_mean = self.pose.copy() if self._prior_mean is None else self._prior_mean
        prior_cov = np.zeros((self._n, 3, 3)) if self._prior_cov is None else self._prior_cov

        assoc, codes, quality = self._associate(z, r_var, detections.templates, prior_mean, prior_cov, known)
        pairs = np.flatnonzero(assoc >= 0)
        ess = self._ess_ratio()
        if pairs.size:
            mature = self._mature(assoc[pairs])
            if mature.any():  # else the poses stay the motion model's draws of predict
                p = pairs[mature]
                self._proposal_and_weights(z[p], r_var[p], assoc[p], prior_mean, prior_cov)
            self._update_landmarks(z[pairs], r_var[pairs], assoc[pairs])
            ess = self._ess_ratio()
        self._prior_mean = self._prior_cov = None

        new_mask = codes == NEW_LANDMARK
        created = self._initialise(z[new_mask], r_var[new_mask], detections.templates[new_mask])
        if known is not None:
            self.true_id[created] = known[new_mask]
        associations = np.where(assoc >= 0, self.ids[np.maximum(assoc, 0)], codes).astype(np.int64)
        created_ids = self.ids[created].copy()

        deleted_ids = self._manage_map(assoc[pairs], created)
        ancestors = self._resample_and_record(ess)
        return UpdateResult(
            associations=associations,
            quality=quality,
            created_ids=created_ids,
            deleted_ids=deleted_ids,
            ancestors=ancestors,
        )

    def _predicted(self, pose: np.ndarray, slots: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Bearings and Jacobians of landmark ``slots`` from ``pose``: ``(N, L)``,
        ``(N, L, 3)``, ``(N, L, 2)`` for poses ``(N, 3)`` (or ``(N, L, 3)``)."""
        if pose.ndim == 2:
            pose = pose[:, None, :]
        return inverse_depth_bearing(pose, self.anchor[:, slots], self.lm_mean[:, slots])

    def _associate(
        self,
        z: np.ndarray,
        r_var: np.ndarray,
        templates: np.ndarray,
        prior_mean: np.ndarray,
        prior_cov: np.ndarray,
        known: np.ndarray | None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Shared by all particles: per detection the slot (-1: none), the code (0 when
        associated, else ``NEW_LANDMARK`` / ``AMBIGUOUS`` / ``APPEARANCE_REJECTED``) and
        the quality ``Q`` of the accepted pairing (1 where none); by the true ids
        ``known`` under known association."""
        k = z.shape[0]
        cfg = self.config
        slots = np.flatnonzero(self.active)
        assoc = np.full(k, -1, dtype=np.int64)
        quality = np.ones(k)
        if slots.size == 0 or k == 0:
            codes = np.full(k, NEW_LANDMARK, dtype=np.int64)
            if known is not None:
                codes[known < 0] = AMBIGUOUS
            return assoc, codes, quality
        w = self._weights()
        pred, h_pose, h_lm = self._predicted(prior_mean, slots)
        s_part = quad_form(h_lm, self.lm_cov[:, slots]) + quad_form(h_pose, prior_cov[:, None])
        centre = np.arctan2(w @ np.sin(pred), w @ np.cos(pred))  # (L,)
        spread = w @ (wrap_angle(pred - centre) ** 2)
        sigma2 = r_var[:, None] + (w @ s_part + spread)[None, :]  # (K, L)
        eta = wrap_angle(z[:, None] - centre[None, :]) ** 2 / sigma2
        # Only landmarks predicted in front of the camera may take a detection; a
        # landmark far outside the view must not absorb one that happens to gate.
        in_view = np.abs(centre) < 0.5 * self.camera.hfov_rad + 3.0 * np.sqrt(sigma2.max(axis=0))
        if known is not None:
            frame = assign_known(known, self.true_id[slots], in_view, np.isin(known, self.true_id[slots]), eta)
            ks = np.flatnonzero(frame.landmark >= 0)
            assoc[ks] = slots[frame.landmark[ks]]
            if cfg.appearance_gate and ks.size:
                quality[ks] = uiqi_pairs(self._templates[assoc[ks]], templates[ks])
            return assoc, frame.code, quality
        bearing_ok = (eta < cfg.gate_accept) & in_view[None, :]
        q = np.ones(eta.shape)
        if cfg.appearance_gate:
            ks, js = np.nonzero(bearing_ok)
            q[ks, js] = uiqi_pairs(self._templates[slots[js]], templates[ks])
        valid = bearing_ok & (q >= cfg.appearance_threshold)
        # Pairs are taken most likely first (eta + log sigma^2, the Gaussian's negative
        # log density): by eta alone, a young landmark with a wide predicted spread would
        # steal the detections of well-known neighbours.
        ks, js = np.nonzero(valid)
        order = np.argsort((eta + np.log(sigma2))[ks, js], kind="stable")
        lm_used = np.zeros(slots.size, dtype=bool)
        for d, j in zip(ks[order], js[order]):  # the few candidate pairs of one frame
            if assoc[d] >= 0 or lm_used[j]:
                continue
            lm_used[j] = True
            assoc[d] = slots[j]
            quality[d] = q[d, j]
        free = assoc < 0
        new = free & np.all(eta > cfg.gate_new, axis=1)
        rejected = free & ~new & np.any(bearing_ok & ~valid, axis=1)
        codes = np.where(~free, 0, np.where(new, NEW_LANDMARK, np.where(rejected, APPEARANCE_REJECTED, AMBIGUOUS)))
        return assoc, codes.astype(np.int64), quality

    def _mature(self, slots: np.ndarray) -> np.ndarray:
        """``(A,)`` bool: the landmark's particle-mean relative depth std ``sigma_rho /
        |rho|`` is below ``delay_depth_ratio`` (it may localise and weigh)."""
        if not np.isfinite(self.config.delay_depth_ratio):
            return np.ones(slots.size, dtype=bool)
        rel = np.sqrt(self.lm_cov[:, slots, 1, 1]) / np.maximum(np.abs(self.lm_mean[:, slots, 1]), 1e-12)
        return self._weights() @ rel < self.config.delay_depth_ratio

    def _proposal_and_weights(
        self,
        z: np.ndarray,
        r_var: np.ndarray,
        slots: np.ndarray,
        prior_mean: np.ndarray,
        prior_cov: np.ndarray,
    ) -> None:
        """FastSLAM 2.0 pose proposal from the associated bearings; sample; weight."""
        mean, cov = prior_mean.copy(), prior_cov.copy()
        log_lik = np.zeros(self._n)
        held_back = np.zeros((self._n, z.shape[0]), dtype=bool)
        for a in range(z.shape[0]):  # a step's few bearings, folded in sequentially
            anchor, lm, sig = self.anchor[:, slots[a]], self.lm_mean[:, slots[a]], self.lm_cov[:, slots[a]]
            pred, h_pose, h_lm = inverse_depth_bearing(mean, anchor, lm)
            nu = wrap_angle(z[a] - pred)
            z_var = r_var[a] + quad_form(h_lm, sig)
            s_var = z_var + quad_form(h_pose, cov)
            use = np.sqrt(sig[:, 1, 1]) < self.config.localise_depth_ratio * np.abs(lm[:, 1])
            inlier = nu * nu < self.config.particle_gate * s_var
            # An outlier in this particle (its landmark hypothesis is far off) costs the
            # density at the gate and moves nothing: a linearised update at such an
            # innovation flings the pose and the landmark.
            log_lik += np.where(use, self._gated_log_pdf(nu, s_var), 0.0)
            held_back[:, a] = ~use
            ok = use & inlier
            mean, cov = ekf_bearing_update(mean, cov, np.where(ok, nu, 0.0), h_pose, np.where(ok, z_var, np.inf))
            mean[:, 2] = wrap_angle(mean[:, 2])
        try:
            root = np.linalg.cholesky(cov)
        except np.linalg.LinAlgError:  # round-off made a covariance indefinite
            evals, evecs = np.linalg.eigh(cov)
            root = evecs * np.sqrt(np.maximum(evals, 0.0))[:, None, :]
        self.pose = mean + (root @ self._rng.standard_normal((self._n, 3, 1)))[:, :, 0]
        self.pose[:, 2] = wrap_angle(self.pose[:, 2])
        if held_back.any():
            # A bearing held back from the proposal still weighs the particle, at the
            # sampled pose (the FastSLAM 1.0 weight): dropping it would compare particles
            # on different measurement sets, and a bearing's density (sigma ~ 2 mrad) is
            # ~e^5, so the particles that do use a landmark would win by that alone.
            pred, _, h_lm = self._predicted(self.pose, slots)
            nu = wrap_angle(z[None, :] - pred)
            z_var = r_var[None, :] + quad_form(h_lm, self.lm_cov[:, slots])
            log_lik += np.sum(np.where(held_back, self._gated_log_pdf(nu, z_var), 0.0), axis=1)
        self.log_weights = self.log_weights + log_lik

    def _gated_log_pdf(self, nu: np.ndarray, s_var: np.ndarray) -> np.ndarray:
        """Log density of innovations ``nu`` (rad) with variance ``s_var`` (rad^2); beyond
        ``particle_gate`` the density at the gate (an outlier of that particle's map)."""
        gate = np.sqrt(self.config.particle_gate * s_var)
        return gaussian_log_pdf(np.where(nu * nu < gate * gate, nu, gate), s_var)

    def _update_landmarks(self, z: np.ndarray, r_var: np.ndarray, slots: np.ndarray) -> None:
        """EKF update of each associated landmark (distinct slots) from the sampled poses."""
        pred, _, h_lm = self._predicted(self.pose, slots)  # (N, A), (N, A, 2)
        nu = wrap_angle(z[None, :] - pred)
        sig = self.lm_cov[:, slots]
        r = np.broadcast_to(r_var, nu.shape)
        inlier = nu * nu < self.config.particle_gate * (r + quad_form(h_lm, sig))
        mu, sig = ekf_bearing_update(
            self.lm_mean[:, slots], sig, np.where(inlier, nu, 0.0), h_lm, np.where(inlier, r, np.inf)
        )
        mu[..., 0] = wrap_angle(mu[..., 0])
        self.lm_mean[:, slots], self.lm_cov[:, slots] = mu, sig

    def _initialise(self, z: np.ndarray, r_var: np.ndarray, templates: np.ndarray) -> np.ndarray:
        """Undelayed inverse-depth landmarks along each new bearing; returns their slots."""
        c = z.shape[0]
        if c == 0:
            return np.zeros(0, dtype=np.int64)
        slots = self._free_slots(c)
        self.anchor[:, slots] = self.pose[:, None, :2]
        self.lm_mean[:, slots, 0] = wrap_angle(self.pose[:, 2:3] + z[None, :])
        self.lm_mean[:, slots, 1] = self._rho0
        self.lm_cov[:, slots] = 0.0
        self.lm_cov[:, slots, 0, 0] = r_var[None, :]
        self.lm_cov[:, slots, 1, 1] = self._sigma_rho**2
        if self.config.appearance_gate:
            self._templates[slots] = templates
        self.active[slots] = True
        self.ids[slots] = np.arange(self._next_id, self._next_id + c)
        self._next_id += c
        self.score[slots] = self.config.hit_initial
        self.confirmed[slots] = False
        return slots

    def _free_slots(self, count: int) -> np.ndarray:
        free = np.flatnonzero(~self.active)
        if free.size < count:
            old = self.active.size
            grow = max(2 * old, old + count - free.size) - old
            self.anchor = np.concatenate([self.anchor, np.zeros((self._n, grow, 2))], axis=1)
            self.lm_mean = np.concatenate([self.lm_mean, np.zeros((self._n, grow, 2))], axis=1)
            self.lm_cov = np.concatenate([self.lm_cov, np.zeros((self._n, grow, 2, 2))], axis=1)
            self.active = np.concatenate([self.active, np.zeros(grow, dtype=bool)])
            self.ids = np.concatenate([self.ids, np.full(grow, -1, dtype=np.int64)])
            self.score = np.concatenate([self.score, np.zeros(grow, dtype=np.int64)])
            self.confirmed = np.concatenate([self.confirmed, np.zeros(grow, dtype=bool)])
            self.true_id = np.concatenate([self.true_id, np.full(grow, -1, dtype=np.int64)])
            self._templates = np.concatenate(
                [self._templates, np.zeros((grow,) + self._templates.shape[1:], dtype=np.float32)]
            )
            free = np.flatnonzero(~self.active)
        return free[:count]

    def _manage_map(self, hit_slots: np.ndarray, created: np.ndarray) -> np.ndarray:
        """Hit-count bookkeeping; returns the deleted ids."""
        if self.config.map_management == "none":
            return np.zeros(0, dtype=np.int64)
        slots = np.flatnonzero(self.active)
        w = self._weights()
        pose = self._pose_mean(w)
        points = inverse_depth_point(self.anchor[:, slots], self.lm_mean[:, slots], self._min_rho)
        d = np.tensordot(w, points, axes=1) - pose[:2]
        bearing = wrap_angle(np.arctan2(d[:, 1], d[:, 0]) - pose[2])
        visible = self.camera.in_view(bearing, self.config.visibility_margin_px) & (
            np.hypot(d[:, 0], d[:, 1]) < self.camera.max_range_m
        )
        hit = np.isin(slots, hit_slots)
        fresh = np.isin(slots, created)
        self.score[slots] += np.where(hit, 1, np.where(visible & ~fresh, -1, 0))
        self.confirmed[slots] |= self.score[slots] >= self.config.hit_confirm
        dead = slots[(self.score[slots] <= 0) & ~self.confirmed[slots]]
        deleted = self.ids[dead].copy()
        self.active[dead] = False
        self.ids[dead] = -1
        return deleted

    def _ess_ratio(self) -> float:
        w, _ = normalise_log_weights(self.log_weights)
        return effective_sample_size(w) / self._n

    def _resample_and_record(self, ess_ratio: float) -> np.ndarray | None:
        """Resample when the ESS/N is below the threshold and run the collectors;
        returns the ancestors, None when it did not resample."""
        w, underflow = normalise_log_weights(self.log_weights)
        ancestors = None
        if ess_ratio < self.config.resample_threshold or self.config.resample_threshold >= 1.0:
            ancestors = self._resampler(w, self._rng)
            self.pose = self.pose[ancestors]
            self.anchor = self.anchor[ancestors]
            self.lm_mean = self.lm_mean[ancestors]
            self.lm_cov = self.lm_cov[ancestors]
            w = np.full(self._n, 1.0 / self._n)
        with np.errstate(divide="ignore"):  # a weight that underflowed to 0 is log 0 = -inf
            log_w = np.log(w)
        lost = w == 0.0
        if ancestors is None and not underflow and lost.any():
            # A weight below the float range (~e^-745 of the largest) is 0 in w; as -inf it
            # would be lost for good, whatever later evidence said. Kept in log space, as
            # ParticleFilter keeps its weights (the others keep their log(w) bit for bit).
            shifted = shift_log_weights(self.log_weights)
            log_w[lost] = shifted[lost] - np.log(np.exp(shifted).sum())
        self.log_weights = log_w
        record = StepRecord(
            ess_ratio=0.0 if underflow else ess_ratio,
            unique_ancestor_ratio=unique_ancestor_ratio(ancestors, self._n),
            landmark_diversity=self.landmark_diversity(),
            pose=self.pose,
            weights=w,
            resampled=ancestors is not None,
            weight_underflow=underflow,
        )
        for collector in self._collectors:
            collector.collect(record)
        return ancestors

    # ------------------------------------------------------------------ outputs
    def _weights(self) -> np.ndarray:
        return normalise_log_weights(self.log_weights)[0]

    def _pose_mean(self, w: np.ndarray) -> np.ndarray:
        hd = np.arctan2(w @ np.sin(self.pose[:, 2]), w @ np.cos(self.pose[:, 2]))
        return np.array([w @ self.pose[:, 0], w @ self.pose[:, 1], float(wrap_angle(hd))])

    def landmark_diversity(self) -> np.ndarray:
        """``(L,)`` distinct particle EKF means / N of each active landmark."""
        return _distinct_ratio(self.lm_mean[:, np.flatnonzero(self.active)])

    def _points(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Active slots, per-particle Cartesian points ``(N, L, 2)`` and covs ``(N, L, 2, 2)``."""
        slots = np.flatnonzero(self.active)
        points, covs = inverse_depth_to_point(
            self.anchor[:, slots], self.lm_mean[:, slots], self.lm_cov[:, slots], self._min_rho
        )
        return slots, points, covs

    def estimate(self) -> MapEstimate:
        """Weighted pose mean (heading on the circle) and moment-matched landmark Gaussians."""
        w = self._weights()
        mean = self._pose_mean(w)
        res = self.pose - mean
        res[:, 2] = wrap_angle(res[:, 2])
        slots, points, covs = self._points()
        lm_mean = np.tensordot(w, points, axes=1)
        dev = points - lm_mean
        lm_cov = np.tensordot(w, covs, axes=1) + np.einsum("n,nli,nlj->lij", w, dev, dev)
        return MapEstimate(
            pose_mean=mean,
            pose_cov=np.einsum("n,ni,nj->ij", w, res, res),
            landmark_ids=self.ids[slots].copy(),
            landmark_means=lm_mean,
            landmark_covs=lm_cov,
        )

    def snapshot(self) -> ParticleSnapshot:
        """Particle poses and each particle's landmark EKF means as Cartesian points."""
        slots, points, _ = self._points()
        return ParticleSnapshot(
            pose=self.pose.copy(),
            landmarks=points,
            landmark_ids=self.ids[slots].copy(),
            weights=self._weights(),
        )

    def diagnostics(self) -> Mapping[str, np.ndarray]:
        """Per-update diagnostics (see ``SlamFilter.diagnostics``), each ``(T,)``."""
        return summary(self._collectors)
