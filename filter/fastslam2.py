"""FastSLAM 2.0 for bearing-only landmarks (Montemerlo, Thrun, Koller, Wegbreit 2003).

A Rao-Blackwellised reference estimator beside the joint-state particle filters: each
particle carries a robot pose and, per landmark, a 2-D EKF (mean and covariance). It
meets ``filter.interface.SlamFilter`` and records the same diagnostics.

Frames and units: the filter frame is the robot's start pose (paper eq. 1, the robot
starts at ``[0, 0, 0]``); metres, radians; bearings robot-frame, positive left.

State (arrays, no per-particle objects; ``N`` particles, ``M`` landmark slots that grow
by doubling):
    ``pose (N, 3)``, ``lm_mean (N, M, 2)``, ``lm_cov (N, M, 2, 2)``, ``active (M,)``,
    ``ids (M,)``, ``score (M,)`` (hit count), ``confirmed (M,)``, ``log_weights (N,)``.

One step:
1. ``predict``: paper eq. 2 (translation along the *new* heading) with speed and
   turn-rate noise, std ``frac * |value| + const``; each particle also keeps its
   linearised Gaussian prior ``N(x_hat, P)`` (control noise through the Jacobian plus
   a small pose jitter that keeps ``P`` full rank).
2. ``update``:
   a. association, shared by all particles: nearest neighbour with hysteresis gates
      (``gate_accept`` = 3.8, ``gate_new`` = 10.8) on ``eta = nu^2 / sigma^2`` with
      ``sigma^2`` the innovation variance of the particle mixture (bearing noise + mean
      per-particle EKF variance + spread of the predicted bearing over particles);
      one-to-one per frame, smallest ``eta`` first.
   b. FastSLAM 2.0 proposal: the associated bearings are folded one after another into
      each particle's pose Gaussian (an EKF update of ``N(x_hat, P)`` with innovation
      variance ``R + H_m Sigma_m H_m^T + H_x P H_x^T``); the pose is then *sampled* from
      that measurement-informed Gaussian. The importance weight is the product of the
      sequential predictive densities ``N(nu_k; 0, S_k)`` (log space).
   c. each associated landmark's EKF is updated from the sampled pose.
   d. undelayed initialisation of new landmarks (see below).
   e. map management by hit count (optional).
   f. resampling (systematic by default) when ESS / N falls below a threshold.

Undelayed bearing-only initialisation -- *a Gaussian sum spread over the particles*:
every particle draws its own range hypothesis ``r ~ log-uniform[init_range_min_m,
init_range_max_m]`` and starts its landmark EKF at ``r`` along its own measured ray,
with along-ray std ``init_along_sigma_ratio * r`` and across-ray std ``r * sigma``.
The particle set thus holds a many-component Gaussian sum along the ray (log-uniform
spacing is uniform in inverse depth, the parametrisation in which a bearing is
linear); the weights of later bearings select the consistent components, while each
component's EKF stays close to linear because its along-ray spread is proportional
to its range.

Map management ("hit_count"): a landmark starts with ``hit_initial`` points, gains one
when associated, loses one when predicted in view (inside the field of view and the
camera's range, from the mean estimate) but not associated; it is deleted at 0 points
unless it has reached ``hit_confirm`` points once (then it is confirmed and kept, so
occlusion -- which the filter cannot predict -- never deletes a mapped landmark).

Appearance (templates, image quality ``Q``) is not used by this reference estimator:
``UpdateResult.quality`` is all ones.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from envs.camera import CameraModel, wrap_angle
from filter.ekf_landmarks import (
    bearing_and_jacobians,
    ekf_bearing_update,
    gaussian_log_pdf,
    quad_form,
    ray_gaussian,
)
from filter.interface import (
    AMBIGUOUS,
    NEW_LANDMARK,
    MapEstimate,
    ParticleSnapshot,
    UpdateResult,
)
from filter.measurements import Detections

_MAP_MANAGEMENT = ("none", "hit_count")
_RESAMPLING = ("systematic", "multinomial", "stratified", "residual")


def _parse_bool(text: str) -> bool:
    low = text.strip().lower()
    if low in ("true", "1", "yes", "on"):
        return True
    if low in ("false", "0", "no", "off"):
        return False
    raise ValueError(f"expected a boolean (true/false), got {text!r}")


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
            proposal covariance full rank (a unicycle cannot move sideways).
        bearing_sigma_scale: factor on each detection's ``sigma_rad`` (>= 1 inflates).
        gate_accept: ``gamma1``, ``eta`` below it associates (95 %, 1 dof: 3.8).
        gate_new: ``gamma2``, ``eta`` above it for every landmark starts a new one
            (99.9 %: 10.8). In between: ambiguous, used for nothing.
        init_range_min_m, init_range_max_m: support of the per-particle log-uniform
            range hypotheses of a new landmark; ``init_range_max_m`` is clipped to the
            camera's ``max_range_m``.
        init_along_sigma_ratio: along-ray std of a hypothesis as a fraction of its range.
        map_management: ``"none"`` or ``"hit_count"`` (see the module docstring).
        hit_initial, hit_confirm: hit-count points at creation and for confirmation.
        visibility_margin_px: a landmark counts as predicted in view only this far
            inside the image borders (its miss is not charged near the border).
        resampling: ``"systematic"``, ``"multinomial"``, ``"stratified"``, ``"residual"``.
        resample_threshold: resample when ESS / N is below this (1.0 = every update).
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
    gate_accept: float = 3.8
    gate_new: float = 10.8
    init_range_min_m: float = 0.5
    init_range_max_m: float = 10.0
    init_along_sigma_ratio: float = 0.3
    map_management: str = "hit_count"
    hit_initial: int = 2
    hit_confirm: int = 6
    visibility_margin_px: float = 4.0
    resampling: str = "systematic"
    resample_threshold: float = 0.5
    initial_capacity: int = 16

    def __post_init__(self) -> None:
        if int(self.n_particles) != self.n_particles or self.n_particles < 1:
            raise ValueError(f"FastSlam2Config.n_particles must be an integer >= 1, got {self.n_particles!r}")
        for name in (
            "speed_noise_frac",
            "speed_noise_mps",
            "turn_noise_frac",
            "turn_noise_radps",
            "pose_jitter_m",
            "pose_jitter_rad",
        ):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0.0):
                raise ValueError(f"FastSlam2Config.{name} must be finite and >= 0, got {value!r}")
        for name in ("bearing_sigma_scale", "init_range_min_m", "init_along_sigma_ratio"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f"FastSlam2Config.{name} must be finite and > 0, got {value!r}")
        if not (self.init_range_max_m > self.init_range_min_m):
            raise ValueError(
                "FastSlam2Config.init_range_max_m must exceed init_range_min_m, got "
                f"{self.init_range_max_m!r} <= {self.init_range_min_m!r}"
            )
        if not (0.0 < self.gate_accept <= self.gate_new):
            raise ValueError(
                f"FastSlam2Config needs 0 < gate_accept <= gate_new, got {self.gate_accept!r}, {self.gate_new!r}"
            )
        if self.map_management not in _MAP_MANAGEMENT:
            raise ValueError(
                f"FastSlam2Config.map_management must be one of {_MAP_MANAGEMENT}, got {self.map_management!r}"
            )
        if not (1 <= self.hit_initial < self.hit_confirm):
            raise ValueError(
                f"FastSlam2Config needs 1 <= hit_initial < hit_confirm, got {self.hit_initial!r}, {self.hit_confirm!r}"
            )
        if self.visibility_margin_px < 0:
            raise ValueError(f"FastSlam2Config.visibility_margin_px must be >= 0, got {self.visibility_margin_px!r}")
        if self.resampling not in _RESAMPLING:
            raise ValueError(f"FastSlam2Config.resampling must be one of {_RESAMPLING}, got {self.resampling!r}")
        if not (0.0 <= self.resample_threshold <= 1.0):
            raise ValueError(f"FastSlam2Config.resample_threshold must lie in [0, 1], got {self.resample_threshold!r}")
        if int(self.initial_capacity) != self.initial_capacity or self.initial_capacity < 1:
            raise ValueError(f"FastSlam2Config.initial_capacity must be an integer >= 1, got {self.initial_capacity!r}")

    def with_overrides(self, overrides: Mapping[str, Any]) -> "FastSlam2Config":
        """A copy with fields replaced; string values (``"n_particles=500"`` style CLI
        input) are parsed to the field's type. Unknown fields raise ``ValueError``."""
        fields = {f.name: f for f in dataclasses.fields(self)}
        changes: dict[str, Any] = {}
        for name, value in overrides.items():
            if name not in fields:
                raise ValueError(
                    f"unknown FastSlam2Config field {name!r}; known fields: {', '.join(sorted(fields))}"
                )
            current = getattr(self, name)
            if isinstance(value, str) and not isinstance(current, str):
                try:
                    if isinstance(current, bool):
                        value = _parse_bool(value)
                    elif isinstance(current, int):
                        value = int(value)
                    else:
                        value = float(value)
                except ValueError as exc:
                    raise ValueError(f"FastSlam2Config.{name}: cannot parse {value!r}: {exc}") from None
            changes[name] = value
        return dataclasses.replace(self, **changes)


def _resample_indices(log_weights: np.ndarray, scheme: str, rng: np.random.Generator) -> np.ndarray:
    """Ancestor indices ``(N,)`` for normalised log weights (finite maximum)."""
    n = log_weights.shape[0]
    w = np.exp(log_weights - log_weights.max())
    w /= w.sum()
    cdf = np.cumsum(w)
    cdf[-1] = 1.0
    if scheme == "multinomial":
        u = rng.random(n)
    elif scheme == "stratified":
        u = (np.arange(n) + rng.random(n)) / n
    elif scheme == "systematic":
        u = (np.arange(n) + rng.random()) / n
    else:  # residual
        counts = np.floor(n * w).astype(np.int64)
        fixed = np.repeat(np.arange(n), counts)
        rest = n - fixed.size
        if rest == 0:
            return fixed
        resid = n * w - counts
        rcdf = np.cumsum(resid / resid.sum())
        rcdf[-1] = 1.0
        extra = np.minimum(np.searchsorted(rcdf, rng.random(rest), side="right"), n - 1)
        return np.concatenate([fixed, extra])
    return np.minimum(np.searchsorted(cdf, u, side="right"), n - 1)


def _distinct_ratio(values: np.ndarray) -> np.ndarray:
    """Per landmark, distinct particle values / N, for ``values (N, L, 2)`` -> ``(L,)``."""
    n = values.shape[0]
    if values.shape[1] == 0:
        return np.zeros(0)
    keys = np.sort(values[..., 0] + 1j * values[..., 1], axis=0)
    return (1 + np.count_nonzero(np.diff(keys, axis=0) != 0, axis=0)) / n


class FastSlam2:
    """FastSLAM 2.0 with bearing-only landmarks; see the module docstring.

    Args:
        config: the settings.
        camera: the camera model (field of view and range for map management and the
            initial range hypotheses).
        rng: the only source of randomness.
    """

    def __init__(self, config: FastSlam2Config, camera: CameraModel, rng: np.random.Generator) -> None:
        if not isinstance(config, FastSlam2Config):
            raise TypeError(f"config must be a FastSlam2Config, got {type(config).__name__}")
        if not isinstance(camera, CameraModel):
            raise TypeError(f"camera must be a CameraModel, got {type(camera).__name__}")
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        self.config = config
        self.camera = camera
        self._rng = rng
        n, m = int(config.n_particles), int(config.initial_capacity)
        self._n = n
        self.pose = np.zeros((n, 3))
        self.lm_mean = np.zeros((n, m, 2))
        self.lm_cov = np.zeros((n, m, 2, 2))
        self.active = np.zeros(m, dtype=bool)
        self.ids = np.full(m, -1, dtype=np.int64)
        self.score = np.zeros(m, dtype=np.int64)
        self.confirmed = np.zeros(m, dtype=bool)
        self.log_weights = np.full(n, -np.log(n))
        self._next_id = 0
        # The linearised motion prior N(x_hat, P) of the pending step (None: no predict
        # since the last update, so the pose is not uncertain beyond the particles).
        self._prior_mean: np.ndarray | None = None
        self._prior_cov: np.ndarray | None = None
        self._range_max_m = float(min(config.init_range_max_m, camera.max_range_m))
        if self._range_max_m <= config.init_range_min_m:
            raise ValueError(
                f"init_range_min_m={config.init_range_min_m} is not below the camera's max_range_m={camera.max_range_m}"
            )
        self._diag: dict[str, list[float]] = {
            key: []
            for key in (
                "ess_ratio",
                "unique_ancestor_ratio",
                "landmark_diversity",
                "position_spread_m",
                "heading_spread_rad",
                "n_landmarks",
                "resampled",
                "weight_underflow",
            )
        }

    # ------------------------------------------------------------------ predict
    def predict(self, odometry: np.ndarray, dt_s: float) -> None:
        """Propagate every particle by paper eq. 2 with sampled control noise.

        Args:
            odometry: ``(2,)`` measured ``(v [m/s], omega [rad/s])``.
            dt_s: time step, seconds, > 0.
        """
        u = np.asarray(odometry, dtype=np.float64)
        if u.shape != (2,) or not np.all(np.isfinite(u)):
            raise ValueError(f"odometry must be a finite (2,) array (v, omega), got {odometry!r}")
        dt = float(dt_s)
        if not (np.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt_s must be finite and > 0, got {dt_s!r}")
        cfg = self.config
        v, om = float(u[0]), float(u[1])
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
        dv = self._rng.standard_normal(self._n) * sv
        do = self._rng.standard_normal(self._n) * so
        new_heading = self.pose[:, 2] + (om + do) * dt
        step = (v + dv) * dt
        self.pose = np.stack(
            [
                self.pose[:, 0] + step * np.cos(new_heading),
                self.pose[:, 1] + step * np.sin(new_heading),
                new_heading,
            ],
            axis=1,
        )
        self.pose += self._rng.standard_normal((self._n, 3)) * np.sqrt(jitter)
        self.pose[:, 2] = wrap_angle(self.pose[:, 2])

    # ------------------------------------------------------------------ update
    def update(self, detections: Detections) -> UpdateResult:
        """Associate, sample the proposal, update the EKFs, add/delete landmarks, resample."""
        if not isinstance(detections, Detections):
            raise TypeError(f"detections must be a Detections, got {type(detections).__name__}")
        k = len(detections)
        z = np.asarray(detections.bearing_rad, dtype=np.float64)
        r_var = (np.asarray(detections.sigma_rad, dtype=np.float64) * self.config.bearing_sigma_scale) ** 2
        prior_mean = self.pose.copy() if self._prior_mean is None else self._prior_mean
        prior_cov = np.zeros((self._n, 3, 3)) if self._prior_cov is None else self._prior_cov

        assoc, new_mask = self._associate(z, r_var, prior_mean, prior_cov)
        slots_by_det = np.full(k, -1, dtype=np.int64)
        pairs = np.flatnonzero(assoc >= 0)
        if pairs.size:
            slots_by_det[pairs] = assoc[pairs]
            self._proposal_and_weights(z[pairs], r_var[pairs], assoc[pairs], prior_mean, prior_cov)
            self._update_landmarks(z[pairs], r_var[pairs], assoc[pairs])
        self._prior_mean = self._prior_cov = None

        created = self._initialise(z[new_mask], r_var[new_mask])
        slots_by_det[np.flatnonzero(new_mask)] = created
        associations = np.where(assoc >= 0, self.ids[np.maximum(assoc, 0)], AMBIGUOUS).astype(np.int64)
        associations[new_mask] = NEW_LANDMARK
        created_ids = self.ids[created].copy()

        deleted_ids = self._manage_map(assoc[assoc >= 0], created)
        self._resample_and_record()
        return UpdateResult(
            associations=associations,
            quality=np.ones(k),
            created_ids=created_ids,
            deleted_ids=deleted_ids,
        )

    def _associate(
        self, z: np.ndarray, r_var: np.ndarray, prior_mean: np.ndarray, prior_cov: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Slot per detection (-1 if none) and the new-landmark mask, shared by particles."""
        k = z.shape[0]
        slots = np.flatnonzero(self.active)
        assoc = np.full(k, -1, dtype=np.int64)
        if slots.size == 0 or k == 0:
            return assoc, np.ones(k, dtype=bool)
        w = self._weights()
        mu = self.lm_mean[:, slots]  # (N, L, 2)
        pred, h_pose, h_lm = bearing_and_jacobians(prior_mean[:, None, :], mu)
        s_part = quad_form(h_lm, self.lm_cov[:, slots]) + quad_form(h_pose, prior_cov[:, None])
        centre = np.arctan2(w @ np.sin(pred), w @ np.cos(pred))  # (L,)
        spread = w @ (wrap_angle(pred - centre) ** 2)
        sigma2 = r_var[:, None] + (w @ s_part + spread)[None, :]  # (K, L)
        eta = wrap_angle(z[:, None] - centre[None, :]) ** 2 / sigma2
        order = np.argsort(eta, axis=None)
        det_used = np.zeros(k, dtype=bool)
        lm_used = np.zeros(slots.size, dtype=bool)
        for flat in order:
            d, j = divmod(int(flat), slots.size)
            if eta[d, j] >= self.config.gate_accept:
                break
            if det_used[d] or lm_used[j]:
                continue
            det_used[d] = lm_used[j] = True
            assoc[d] = slots[j]
        new_mask = (assoc < 0) & (eta.min(axis=1) > self.config.gate_new)
        return assoc, new_mask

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
        for a in range(z.shape[0]):  # a step's few bearings, folded in sequentially
            mu, sig = self.lm_mean[:, slots[a]], self.lm_cov[:, slots[a]]
            pred, h_pose, h_lm = bearing_and_jacobians(mean, mu)
            nu = wrap_angle(z[a] - pred)
            z_var = r_var[a] + quad_form(h_lm, sig)
            log_lik += gaussian_log_pdf(nu, z_var + quad_form(h_pose, cov))
            mean, cov = ekf_bearing_update(mean, cov, nu, h_pose, z_var)
            mean[:, 2] = wrap_angle(mean[:, 2])
        try:
            root = np.linalg.cholesky(cov)
        except np.linalg.LinAlgError:  # round-off made a covariance indefinite
            evals, evecs = np.linalg.eigh(cov)
            root = evecs * np.sqrt(np.maximum(evals, 0.0))[:, None, :]
        self.pose = mean + (root @ self._rng.standard_normal((self._n, 3, 1)))[:, :, 0]
        self.pose[:, 2] = wrap_angle(self.pose[:, 2])
        self.log_weights = self.log_weights + log_lik

    def _update_landmarks(self, z: np.ndarray, r_var: np.ndarray, slots: np.ndarray) -> None:
        """EKF update of each associated landmark (distinct slots) from the sampled poses."""
        mu, sig = self.lm_mean[:, slots], self.lm_cov[:, slots]  # (N, A, 2), (N, A, 2, 2)
        pred, _, h_lm = bearing_and_jacobians(self.pose[:, None, :], mu)
        nu = wrap_angle(z[None, :] - pred)
        mu, sig = ekf_bearing_update(mu, sig, nu, h_lm, np.broadcast_to(r_var, nu.shape))
        self.lm_mean[:, slots], self.lm_cov[:, slots] = mu, sig

    def _initialise(self, z: np.ndarray, r_var: np.ndarray) -> np.ndarray:
        """Undelayed per-particle range hypotheses along each new bearing; returns slots."""
        c = z.shape[0]
        if c == 0:
            return np.zeros(0, dtype=np.int64)
        slots = self._free_slots(c)
        lo, hi = np.log(self.config.init_range_min_m), np.log(self._range_max_m)
        rng_m = np.exp(self._rng.uniform(lo, hi, size=(self._n, c)))
        direction = self.pose[:, 2:3] + z[None, :]
        along = self.config.init_along_sigma_ratio * rng_m
        across = rng_m * np.sqrt(r_var)[None, :]
        mu, sig = ray_gaussian(self.pose[:, None, :2], direction, rng_m, along, across)
        self.lm_mean[:, slots], self.lm_cov[:, slots] = mu, sig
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
            new = max(2 * old, old + count - free.size)
            grow = new - old
            self.lm_mean = np.concatenate([self.lm_mean, np.zeros((self._n, grow, 2))], axis=1)
            self.lm_cov = np.concatenate([self.lm_cov, np.zeros((self._n, grow, 2, 2))], axis=1)
            self.active = np.concatenate([self.active, np.zeros(grow, dtype=bool)])
            self.ids = np.concatenate([self.ids, np.full(grow, -1, dtype=np.int64)])
            self.score = np.concatenate([self.score, np.zeros(grow, dtype=np.int64)])
            self.confirmed = np.concatenate([self.confirmed, np.zeros(grow, dtype=bool)])
            free = np.flatnonzero(~self.active)
        return free[:count]

    def _manage_map(self, hit_slots: np.ndarray, created: np.ndarray) -> np.ndarray:
        """Hit-count bookkeeping; returns the deleted ids."""
        if self.config.map_management == "none":
            return np.zeros(0, dtype=np.int64)
        slots = np.flatnonzero(self.active)
        w = self._weights()
        xy = w @ self.pose[:, :2]
        heading = np.arctan2(w @ np.sin(self.pose[:, 2]), w @ np.cos(self.pose[:, 2]))
        d = np.tensordot(w, self.lm_mean[:, slots], axes=1) - xy
        bearing = wrap_angle(np.arctan2(d[:, 1], d[:, 0]) - heading)
        visible = self.camera.in_view(bearing, self.config.visibility_margin_px) & (
            np.hypot(d[:, 0], d[:, 1]) < self.camera.max_range_m
        )
        hit = np.isin(slots, hit_slots)
        fresh = np.isin(slots, created)
        delta = np.where(hit, 1, np.where(visible & ~fresh, -1, 0))
        self.score[slots] += delta
        self.confirmed[slots] |= self.score[slots] >= self.config.hit_confirm
        dead = slots[(self.score[slots] <= 0) & ~self.confirmed[slots]]
        deleted = self.ids[dead].copy()
        self.active[dead] = False
        self.ids[dead] = -1
        return deleted

    def _resample_and_record(self) -> None:
        lw = self.log_weights
        underflow = not np.any(np.isfinite(lw))
        if underflow:
            lw = np.zeros(self._n)
        lw = np.where(np.isnan(lw), -np.inf, lw)
        top = lw.max()
        lw = lw - (top + np.log(np.exp(lw - top).sum()))
        w = np.exp(lw)
        ess_ratio = 1.0 / (self._n * float(np.sum(w * w)))
        resampled = ess_ratio < self.config.resample_threshold or self.config.resample_threshold >= 1.0
        unique_ratio = 1.0
        if resampled:
            idx = _resample_indices(lw, self.config.resampling, self._rng)
            unique_ratio = np.unique(idx).size / self._n
            self.pose = self.pose[idx]
            self.lm_mean = self.lm_mean[idx]
            self.lm_cov = self.lm_cov[idx]
            lw = np.full(self._n, -np.log(self._n))
        self.log_weights = lw
        slots = np.flatnonzero(self.active)
        w = np.exp(lw)
        pos_mean = w @ self.pose[:, :2]
        pos_spread = float(np.sqrt(w @ np.sum((self.pose[:, :2] - pos_mean) ** 2, axis=1)))
        hd = np.arctan2(w @ np.sin(self.pose[:, 2]), w @ np.cos(self.pose[:, 2]))
        hd_spread = float(np.sqrt(w @ wrap_angle(self.pose[:, 2] - hd) ** 2))
        diversity = _distinct_ratio(self.lm_mean[:, slots])
        self._diag["ess_ratio"].append(ess_ratio)
        self._diag["unique_ancestor_ratio"].append(unique_ratio)
        self._diag["landmark_diversity"].append(float(diversity.mean()) if diversity.size else np.nan)
        self._diag["position_spread_m"].append(pos_spread)
        self._diag["heading_spread_rad"].append(hd_spread)
        self._diag["n_landmarks"].append(float(slots.size))
        self._diag["resampled"].append(float(resampled))
        self._diag["weight_underflow"].append(float(underflow))

    # ------------------------------------------------------------------ outputs
    def _weights(self) -> np.ndarray:
        lw = self.log_weights
        w = np.exp(lw - lw.max())
        return w / w.sum()

    def estimate(self) -> MapEstimate:
        """Weighted pose mean (heading on the circle) and moment-matched landmark Gaussians."""
        w = self._weights()
        xy = w @ self.pose[:, :2]
        hd = float(np.arctan2(w @ np.sin(self.pose[:, 2]), w @ np.cos(self.pose[:, 2])))
        res = np.concatenate([self.pose[:, :2] - xy, wrap_angle(self.pose[:, 2:3] - hd)], axis=1)
        pose_cov = np.einsum("n,ni,nj->ij", w, res, res)
        slots = np.flatnonzero(self.active)
        mu = self.lm_mean[:, slots]
        lm_mean = np.einsum("n,nlk->lk", w, mu)
        dev = mu - lm_mean
        lm_cov = np.einsum("n,nlij->lij", w, self.lm_cov[:, slots]) + np.einsum(
            "n,nli,nlj->lij", w, dev, dev
        )
        return MapEstimate(
            pose_mean=np.array([xy[0], xy[1], float(wrap_angle(hd))]),
            pose_cov=pose_cov,
            landmark_ids=self.ids[slots].copy(),
            landmark_means=lm_mean,
            landmark_covs=lm_cov,
        )

    def snapshot(self) -> ParticleSnapshot:
        """Particle poses and per-particle landmark EKF means of the active landmarks."""
        slots = np.flatnonzero(self.active)
        return ParticleSnapshot(
            pose=self.pose.copy(),
            landmarks=self.lm_mean[:, slots].copy(),
            landmark_ids=self.ids[slots].copy(),
            weights=self._weights(),
        )

    def diagnostics(self) -> Mapping[str, np.ndarray]:
        """Per-update diagnostics (see ``SlamFilter.diagnostics``), each ``(T,)``."""
        return {key: np.asarray(values, dtype=np.float64) for key, values in self._diag.items()}
