"""Batch smoother reference: the MAP trajectory and map of a whole episode (GTSAM).

After an episode, every odometry reading and every bearing with its *true* landmark
association go into one factor graph; Levenberg-Marquardt (or Dogleg) finds the
maximum a posteriori trajectory and map. No causal estimator can beat this with the
same measurements, so it is the floor of every score table.

Frames and units: the filter frame (robot start pose at ``[0, 0, 0]``, paper eq. 1);
metres, radians; bearings robot-frame, positive left.

The graph:
* a tight prior on pose 0 at the origin;
* one ``BetweenFactorPose2`` per odometry reading, the noise-free increment of paper
  eq. 2 (translation along the new heading) with covariance ``J diag(sv^2, so^2) J^T``
  from the speed / turn-rate noise (std ``frac * |value| + const``) plus a floor
  (``floor_sigma_m``, ``floor_sigma_rad``) for what eq. 2 cannot express (slip,
  contact with walls) and to keep it full rank. The floor is not small against the
  model's own noise at the built-in worlds' speeds (about 0.5 m/s, dt 0.1 s; helper
  109): it is 31 % of the along-track variance, 66-79 % of the heading's and nearly all
  of the lateral one (70x the model's std there, where the env moves no robot sideways),
  so the smoother's covariances are larger than its errors (NEES 1.66 for 3 dof on poses
  and 1.42 for 2 on landmarks in a simulation drawn from this model; 2.87 and 1.87 with
  a floor of 1e-4). Floors of 1e-6 to 1e-5 make LM give up on most seeds; about 3e-4
  still converges. It is kept at 2e-3 m / 1e-3 rad, as every smoother figure here was
  measured with it;
* one ``BearingFactor2D`` per bearing, std = the bearing's ``sigma_rad``.

The noise std belongs to the true speed and turn rate, which the smoother does not
know. Taken at the measured ones, a reading that came out high gets a larger std and
less weight than one that came out low, and the solution is shrunk (by 5 % at 4x the
built-in odometry noise: 0.32 m position RMSE where 0.08 m is possible). So after the
first solve the graph is solved again (``reweight_passes`` times) with the stds taken
at the speed and turn rate of the solved increments, starting from that solution.

Landmarks are initialised by linear least-squares triangulation of their rays from the
dead-reckoned trajectory (from the contiguous sighting with the widest parallax, since
rays of distant passes disagree by the drift). A landmark with fewer than
``min_bearings`` bearings, or whose rays span less than ``min_parallax_rad``, or whose
triangulation lies behind its rays, is left out with all its bearings (a single-bearing
landmark makes the system singular).
``SmootherResult.excluded_ids`` says which.

``import gtsam`` happens inside ``smooth``: the package is the optional extra
``bearing-slam[gtsam]``; without it ``smooth`` raises ``SmootherUnavailable``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from envs.camera import wrap_angle
from filter.config import MAX_NOISE_STD, check_field_types
from filter.measurements import MAX_SIGMA_RAD, MIN_SIGMA_RAD
from filter.motion import MAX_DT_S, MAX_ODOMETRY


#: Largest ``SmootherConfig.max_iterations``: GTSAM takes the cap as a C ``int``.
MAX_ITERATIONS = 2**31 - 1

#: Largest ``SmootherConfig.reweight_passes``.
MAX_REWEIGHT_PASSES = 10

#: Largest landmark id: a GTSAM symbol keeps its index in 56 bits (``L(2**56)`` raises
#: "Symbol index is too large").
MAX_LANDMARK_ID = 2**56 - 1


class SmootherUnavailable(ImportError):
    """GTSAM is not installed (``pip install 'bearing-slam[gtsam]'``)."""


@dataclass(frozen=True)
class SmootherConfig:
    """Settings of ``smooth``.

    Attributes:
        speed_noise_frac, speed_noise_mps: odometry speed noise std ``frac * |v| + const``
            (m/s).
        turn_noise_frac, turn_noise_radps: turn-rate noise std ``frac * |omega| + const``
            (rad/s). All four lie in [0, ``filter.config.MAX_NOISE_STD``].
        floor_sigma_m, floor_sigma_rad: per-step std added to every odometry factor.
        prior_sigma_m, prior_sigma_rad: std of the prior on the start pose.
        min_bearings: landmarks with fewer bearings are left out.
        min_parallax_rad: landmarks whose world-frame rays span less are left out.
        optimizer: ``"lm"`` (Levenberg-Marquardt) or ``"dogleg"``.
        lambda_initial: LM's initial damping; 1 avoids a local minimum with a
            landmark flung far away that the default (1e-5) fell into.
        lambda_upper_bound: LM gives up when its damping passes this (GTSAM's default
            1e5); giving up means *not converged*.
        max_iterations: iteration cap, at most ``MAX_ITERATIONS``; reaching it means *not
            converged*.
        relative_error_tol, absolute_error_tol: GTSAM's stopping tolerances, finite and
            >= 0.
        max_landmark_distance_m: a solution with a landmark farther than this from every
            pose that saw it is a local minimum (*not converged*).
        reweight_passes: re-solves, in [0, ``MAX_REWEIGHT_PASSES``], with the odometry
            noise std taken at the previous solution's speed and turn rate rather than
            the measured ones (module docstring); 0 keeps the measured ones. Each pass
            must converge.
        marginals: compute pose and landmark marginal covariances.
    """

    speed_noise_frac: float = 0.05
    speed_noise_mps: float = 0.01
    turn_noise_frac: float = 0.05
    turn_noise_radps: float = 0.02
    floor_sigma_m: float = 2e-3
    floor_sigma_rad: float = 1e-3
    prior_sigma_m: float = 1e-6
    prior_sigma_rad: float = 1e-6
    min_bearings: int = 3
    min_parallax_rad: float = float(np.deg2rad(2.0))
    optimizer: str = "lm"
    lambda_initial: float = 1.0
    lambda_upper_bound: float = 1e5
    max_iterations: int = 200
    relative_error_tol: float = 1e-9
    absolute_error_tol: float = 1e-12
    max_landmark_distance_m: float = 50.0
    reweight_passes: int = 1
    marginals: bool = True

    def __post_init__(self) -> None:
        check_field_types(self, finite_floats=False)  # a string or bool no number, an int no float
        for name in (
            "speed_noise_frac",
            "speed_noise_mps",
            "turn_noise_frac",
            "turn_noise_radps",
        ):
            value = getattr(self, name)
            # As the filters' (filter.config.MAX_NOISE_STD): 1e200 gave inf and NaN covariances.
            if not (np.isfinite(value) and 0.0 <= value <= MAX_NOISE_STD):
                raise ValueError(f"SmootherConfig.{name} must lie in [0, {MAX_NOISE_STD:g}], got {value!r}")
        for name in (
            "floor_sigma_m",
            "floor_sigma_rad",
            "prior_sigma_m",
            "prior_sigma_rad",
            "lambda_initial",
            "lambda_upper_bound",
            "max_landmark_distance_m",
        ):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f"SmootherConfig.{name} must be finite and > 0, got {value!r}")
        if int(self.min_bearings) != self.min_bearings or self.min_bearings < 2:
            raise ValueError(f"SmootherConfig.min_bearings must be an integer >= 2, got {self.min_bearings!r}")
        if not (0.0 <= self.min_parallax_rad < np.pi):
            raise ValueError(f"SmootherConfig.min_parallax_rad must lie in [0, pi), got {self.min_parallax_rad!r}")
        if self.optimizer not in ("lm", "dogleg"):
            raise ValueError(f"SmootherConfig.optimizer must be 'lm' or 'dogleg', got {self.optimizer!r}")
        if not 0 <= self.reweight_passes <= MAX_REWEIGHT_PASSES:
            raise ValueError(
                f"SmootherConfig.reweight_passes must be an integer in [0, {MAX_REWEIGHT_PASSES}], got {self.reweight_passes!r}"
            )
        if not 1 <= self.max_iterations <= MAX_ITERATIONS:
            raise ValueError(
                f"SmootherConfig.max_iterations must be an integer in [1, {MAX_ITERATIONS}], got {self.max_iterations!r}"
            )
        for name in ("relative_error_tol", "absolute_error_tol"):
            # NaN or < 0 never stops the optimizer, inf stops it at once (as converged).
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0.0):
                raise ValueError(f"SmootherConfig.{name} must be finite and >= 0, got {value!r}")


@dataclass(frozen=True)
class BearingObservations:
    """Every labelled bearing of an episode, flat arrays of length ``B``.

    Attributes:
        pose_index: ``(B,)`` int64 in ``[0, T]``: the pose the bearing was taken from
            (pose ``t`` is the one after the ``t``-th odometry reading; 0 is the start).
        landmark_id: ``(B,)`` int64 in [0, ``MAX_LANDMARK_ID``], the true landmark id.
        bearing_rad: ``(B,)`` robot-frame bearings, finite.
        sigma_rad: ``(B,)`` their standard deviations, in [``MIN_SIGMA_RAD``,
            ``MAX_SIGMA_RAD``] (``filter.measurements``, as a detection's).
    """

    pose_index: np.ndarray
    landmark_id: np.ndarray
    bearing_rad: np.ndarray
    sigma_rad: np.ndarray

    def __post_init__(self) -> None:
        b = np.shape(self.pose_index)
        if len(b) != 1:
            raise ValueError(f"BearingObservations.pose_index must be 1-D, got shape {b}")
        for name in ("landmark_id", "bearing_rad", "sigma_rad"):
            if np.shape(getattr(self, name)) != b:
                raise ValueError(
                    f"BearingObservations.{name} must have shape {b}, got {np.shape(getattr(self, name))}"
                )
        for name in ("bearing_rad", "sigma_rad"):
            if np.asarray(getattr(self, name)).dtype.kind not in "iuf":
                raise ValueError(f"BearingObservations.{name} must be real numbers, got dtype {np.asarray(getattr(self, name)).dtype}")
        if not np.all(np.isfinite(self.bearing_rad)):
            raise ValueError("BearingObservations.bearing_rad contains NaN or inf")
        # As a detection's: a sigma whose square under- or overflows gives an inf or NaN error.
        sigma = np.asarray(self.sigma_rad, dtype=np.float64)
        if not np.all((sigma >= MIN_SIGMA_RAD) & (sigma <= MAX_SIGMA_RAD)):
            raise ValueError(
                f"BearingObservations.sigma_rad must lie in [{MIN_SIGMA_RAD:g}, {MAX_SIGMA_RAD:.6g}] rad (finite)"
            )
        for name in ("pose_index", "landmark_id"):
            if np.asarray(getattr(self, name)).dtype.kind not in "iu":
                raise ValueError(f"BearingObservations.{name} must be integers, got dtype {np.asarray(getattr(self, name)).dtype}")
        ids = np.asarray(self.landmark_id)
        if np.any(ids < 0) or np.any(ids > MAX_LANDMARK_ID):
            raise ValueError(
                f"BearingObservations.landmark_id must lie in [0, {MAX_LANDMARK_ID}] (true ids only; "
                f"GTSAM's landmark keys hold 56 bits)"
            )


@dataclass(frozen=True)
class SmootherResult:
    """The smoother's answer. Scores must use it only when ``converged`` is true.

    Attributes:
        converged: the optimizer stopped on its tolerance (not the iteration cap), the
            error is finite and no landmark was flung beyond ``max_landmark_distance_m``.
        message: why not, when not converged (empty otherwise).
        trajectory: ``(T+1, 3)`` poses ``[x m, y m, phi rad]`` in the filter frame.
        pose_covs: ``(T+1, 3, 3)`` marginal covariances in the smoother's frame (the start
            pose's, like ``trajectory``; GTSAM gives each in its own pose's frame), or None.
        landmark_ids: ``(L,)`` int64, the landmarks solved for (sorted).
        landmark_positions: ``(L, 2)`` metres, filter frame, in ``landmark_ids`` order.
        landmark_covs: ``(L, 2, 2)`` or None.
        excluded_ids: ``(E,)`` int64, landmarks left out (too few bearings, too little
            parallax, or triangulated behind their rays).
        dead_reckoning: ``(T+1, 3)`` the odometry-only trajectory used to initialise.
        initial_error, final_error: GTSAM graph error (half the sum of squared
            whitened residuals) at the initial values and at the solution, both of the
            last pass's graph (its odometry stds).
        iterations: optimizer iterations, summed over the passes.
        n_bearings: bearing factors used.
        solve_time_s: wall time of graph build plus optimisation plus marginals.
    """

    converged: bool
    message: str
    trajectory: np.ndarray
    pose_covs: np.ndarray | None
    landmark_ids: np.ndarray
    landmark_positions: np.ndarray
    landmark_covs: np.ndarray | None
    excluded_ids: np.ndarray
    dead_reckoning: np.ndarray
    initial_error: float
    final_error: float
    iterations: int
    n_bearings: int
    solve_time_s: float


def odometry_increments(odometry: np.ndarray, dt_s: float) -> np.ndarray:
    """Per-step pose increments ``(T, 3)`` in the frame of the previous pose (eq. 2).

    ``[v dt cos(omega dt), v dt sin(omega dt), omega dt]``: the translation follows the
    new heading, as the paper's process model.
    """
    v, om = odometry[:, 0], odometry[:, 1]
    dphi = om * dt_s
    return np.stack([v * dt_s * np.cos(dphi), v * dt_s * np.sin(dphi), dphi], axis=1)


def dead_reckon(odometry: np.ndarray, dt_s: float, start: np.ndarray | None = None) -> np.ndarray:
    """Compose eq. 2 over ``odometry (T, 2)``; returns ``(T+1, 3)`` from ``start`` (origin)."""
    odometry = _check_odometry(odometry)
    heading = np.cumsum(np.concatenate([[0.0 if start is None else float(start[2])], odometry[:, 1] * dt_s]))
    step = odometry[:, 0] * dt_s
    x0 = np.zeros(2) if start is None else np.asarray(start[:2], dtype=np.float64)
    xy = np.zeros((odometry.shape[0] + 1, 2))
    xy[0] = x0
    xy[1:] = x0 + np.cumsum(np.stack([step * np.cos(heading[1:]), step * np.sin(heading[1:])], axis=1), axis=0)
    return np.concatenate([xy, wrap_angle(heading)[:, None]], axis=1)


def _check_odometry(odometry: np.ndarray) -> np.ndarray:
    if np.asarray(odometry).dtype.kind not in "iuf":
        raise ValueError(f"odometry must be real numbers (v, omega), got dtype {np.asarray(odometry).dtype}")
    odometry = np.asarray(odometry, dtype=np.float64)
    if odometry.ndim != 2 or odometry.shape[1] != 2:
        raise ValueError(f"odometry must have shape (T, 2) (v, omega), got {odometry.shape}")
    if not np.all(np.isfinite(odometry)):
        raise ValueError("odometry contains NaN or inf")
    # As the filters' (filter.motion): beyond it the odometry covariances overflow to inf/NaN.
    if np.any(np.abs(odometry) > MAX_ODOMETRY):
        raise ValueError(f"odometry exceeds {MAX_ODOMETRY:g} (m/s, rad/s) in magnitude")
    return odometry


def triangulate(
    poses: np.ndarray, bearing_rad: np.ndarray
) -> tuple[np.ndarray, float, bool]:
    """Least-squares intersection of bearing rays.

    Args:
        poses: ``(B, 3)`` poses the bearings were taken from.
        bearing_rad: ``(B,)`` robot-frame bearings.

    Returns:
        ``(point, parallax, ahead)``: ``point (2,)`` in the poses' frame (NaN when the
        rays are near parallel), the rays' angular span (parallax, radians) and whether
        the point lies in front of (positive depth along) every ray (False for NaN).
    """
    direction = poses[:, 2] + bearing_rad
    d = np.stack([np.cos(direction), np.sin(direction)], axis=1)
    proj = np.eye(2) - d[:, :, None] * d[:, None, :]  # (B, 2, 2): removes the along-ray part
    a = proj.sum(axis=0)
    b = np.einsum("bij,bj->i", proj, poses[:, :2])
    centre = np.arctan2(np.sin(direction).mean(), np.cos(direction).mean())
    rel = wrap_angle(direction - centre)
    parallax = float(rel.max() - rel.min())
    if np.linalg.cond(a) > 1e12:
        return np.full(2, np.nan), parallax, False
    point = np.linalg.solve(a, b)
    ahead = bool(np.all(np.einsum("bi,bi->b", point - poses[:, :2], d) > 0.0))
    return point, parallax, ahead


def _initial_point(
    dr: np.ndarray, pose_index: np.ndarray, bearing: np.ndarray, min_parallax_rad: float
) -> np.ndarray | None:
    """Triangulated initial position of one landmark, or None to leave it out.

    Dead reckoning drifts, so rays from distant passes (a loop closure) need not meet:
    the landmark is triangulated from its single contiguous sighting with the widest
    parallax, falling back to all rays; the point must lie ahead of the rays used.
    """
    _, parallax_all, _ = triangulate(dr[pose_index], bearing)
    if parallax_all < min_parallax_rad:
        return None
    order = np.argsort(pose_index, kind="stable")
    idx, brg = pose_index[order], bearing[order]
    segments = np.split(np.arange(idx.size), np.flatnonzero(np.diff(idx) > 1) + 1)
    candidates = [triangulate(dr[idx[seg]], brg[seg]) for seg in segments if seg.size >= 2]
    if candidates:
        point, parallax, ahead = max(candidates, key=lambda c: c[1])
        if parallax >= min_parallax_rad and ahead and np.all(np.isfinite(point)):
            return point
    point, _, ahead = triangulate(dr[idx], brg)
    if ahead and np.all(np.isfinite(point)):
        return point
    return None


def _import_gtsam():
    try:
        import gtsam
    except ImportError as exc:  # the optional extra
        raise SmootherUnavailable(
            "the batch smoother needs GTSAM: pip install 'bearing-slam[gtsam]' (gtsam>=4.2)"
        ) from exc
    return gtsam


def smooth(
    odometry: np.ndarray,
    dt_s: float,
    observations: BearingObservations,
    config: SmootherConfig = SmootherConfig(),
) -> SmootherResult:
    """MAP trajectory and map of one episode from odometry and truly-associated bearings.

    Args:
        odometry: ``(T, 2)`` measured ``(v [m/s], omega [rad/s])`` per step.
        dt_s: time step, seconds.
        observations: every bearing with its true landmark id and pose index.
        config: noise model and optimizer settings.

    Returns:
        A ``SmootherResult``; check ``converged`` before using its numbers.

    Raises:
        SmootherUnavailable: GTSAM is not installed (raised after the argument checks).
        ValueError: odometry not a finite ``(T, 2)`` array within ``MAX_ODOMETRY``,
            ``dt_s`` not a number in ``(0, MAX_DT_S]``, or a ``pose_index`` beyond ``T``.
        TypeError: ``observations`` or ``config`` of the wrong type.
    """
    odometry = _check_odometry(odometry)
    if np.ndim(dt_s) != 0 or np.asarray(dt_s).dtype.kind not in "iuf":
        raise ValueError(f"dt_s must be a number, got {dt_s!r}")
    dt = float(dt_s)
    if not (np.isfinite(dt) and 0.0 < dt <= MAX_DT_S):
        raise ValueError(f"dt_s must be finite, > 0 and <= {MAX_DT_S:g} s, got {dt_s!r}")
    if not isinstance(observations, BearingObservations):
        raise TypeError(f"observations must be BearingObservations, got {type(observations).__name__}")
    if not isinstance(config, SmootherConfig):
        raise TypeError(f"config must be SmootherConfig, got {type(config).__name__}")
    n_steps = odometry.shape[0]
    pose_index = np.asarray(observations.pose_index, dtype=np.int64)
    if pose_index.size and (pose_index.min() < 0 or pose_index.max() > n_steps):
        raise ValueError(f"BearingObservations.pose_index must lie in [0, {n_steps}] for {n_steps} odometry steps")
    lm_id = np.asarray(observations.landmark_id, dtype=np.int64)
    bearing = wrap_angle(np.asarray(observations.bearing_rad, dtype=np.float64))
    sigma = np.asarray(observations.sigma_rad, dtype=np.float64)
    # After the argument checks: bad input is named whether or not the extra is installed.
    gtsam = _import_gtsam()
    from gtsam.symbol_shorthand import L, X

    t_start = time.perf_counter()

    cfg = config
    dr = dead_reckon(odometry, dt)
    graph = gtsam.NonlinearFactorGraph()  # the prior and the bearings; odometry per pass below
    initial = gtsam.Values()
    graph.add(
        gtsam.PriorFactorPose2(
            X(0),
            gtsam.Pose2(0.0, 0.0, 0.0),
            gtsam.noiseModel.Diagonal.Sigmas(np.array([cfg.prior_sigma_m, cfg.prior_sigma_m, cfg.prior_sigma_rad])),
        )
    )
    for t in range(n_steps + 1):
        initial.insert(X(t), gtsam.Pose2(*dr[t]))
    inc = odometry_increments(odometry, dt)

    def with_odometry(noise_at: np.ndarray):
        full = gtsam.NonlinearFactorGraph()
        full.push_back(graph)
        for t, cov in enumerate(_odometry_covariances(odometry, dt, cfg, noise_at)):
            full.add(
                gtsam.BetweenFactorPose2(
                    X(t), X(t + 1), gtsam.Pose2(*inc[t]), gtsam.noiseModel.Gaussian.Covariance(cov)
                )
            )
        return full

    kept, excluded = [], []
    positions: dict[int, np.ndarray] = {}
    order = np.argsort(lm_id, kind="stable")
    ids_sorted = lm_id[order]
    bounds = np.flatnonzero(np.diff(ids_sorted)) + 1
    for group in np.split(order, bounds) if order.size else []:
        lid = int(lm_id[group[0]])
        if group.size < cfg.min_bearings:
            excluded.append(lid)
            continue
        point = _initial_point(dr, pose_index[group], bearing[group], cfg.min_parallax_rad)
        if point is None:
            excluded.append(lid)
            continue
        kept.append(lid)
        positions[lid] = point
        initial.insert(L(lid), gtsam.Point2(*point))
        for b in group:
            graph.add(
                gtsam.BearingFactor2D(
                    X(int(pose_index[b])),
                    L(lid),
                    gtsam.Rot2(float(bearing[b])),
                    gtsam.noiseModel.Isotropic.Sigma(1, float(sigma[b])),
                )
            )
    n_bearings = int(sum(np.count_nonzero(lm_id == lid) for lid in kept))

    # Pass 0 takes the odometry noise std at the measured speed and turn rate; each
    # reweighting pass at the previous solution's (SmootherConfig.reweight_passes).
    values, message, iterations, noise_at = initial, "", 0, odometry
    for _ in range(1 + cfg.reweight_passes):
        full = with_odometry(noise_at)
        optimizer = _optimizer(gtsam, full, values, cfg)
        try:
            values = optimizer.optimize()
        except RuntimeError as exc:  # e.g. IndeterminateSystemException
            message = f"optimizer failed: {_first_paragraph(str(exc))}"
        iterations += int(optimizer.iterations())
        final_error = float(full.error(values))
        if message:
            break
        if cfg.optimizer == "lm" and optimizer.lambda_() >= cfg.lambda_upper_bound:
            # LM returns normally when its damping passes the bound: it gave up, it did
            # not meet a tolerance.
            message = f"Levenberg-Marquardt gave up (lambda above {cfg.lambda_upper_bound:g}) with error {final_error:.6g}"
        elif optimizer.iterations() >= cfg.max_iterations:
            message = f"hit the iteration cap ({cfg.max_iterations}) with error {final_error:.6g}"
        if message:
            break
        noise_at = _solved_odometry(values, n_steps, dt)
    graph = full
    initial_error = float(graph.error(initial))

    traj = np.array([[*_pose_tuple(values.atPose2(X(t)))] for t in range(n_steps + 1)])
    lm_ids = np.array(kept, dtype=np.int64)
    lm_pos = np.array([values.atPoint2(L(lid)) for lid in kept], dtype=np.float64).reshape(-1, 2)

    if not message:
        if not np.isfinite(final_error) or not np.all(np.isfinite(traj)) or not np.all(np.isfinite(lm_pos)):
            message = "non-finite solution"
        else:
            far = _flung_landmarks(traj, lm_ids, lm_pos, pose_index, lm_id, cfg.max_landmark_distance_m)
            if far.size:
                message = f"local minimum: landmarks {far.tolist()} ended > {cfg.max_landmark_distance_m} m from their poses"
    converged = not message

    pose_covs = lm_covs = None
    if cfg.marginals and converged:
        try:
            marginals = gtsam.Marginals(graph, values)
            # GTSAM's Pose2 marginals are in each pose's own frame; rotate them into the
            # smoother's (the start pose's) frame, like the trajectory.
            local = np.array([marginals.marginalCovariance(X(t)) for t in range(n_steps + 1)])
            c, s_ = np.cos(traj[:, 2]), np.sin(traj[:, 2])
            rot = np.zeros((n_steps + 1, 3, 3))
            rot[:, 0, 0], rot[:, 0, 1], rot[:, 1, 0], rot[:, 1, 1], rot[:, 2, 2] = c, -s_, s_, c, 1.0
            pose_covs = rot @ local @ rot.transpose(0, 2, 1)
            lm_covs = np.array([marginals.marginalCovariance(L(lid)) for lid in kept]).reshape(-1, 2, 2)
        except RuntimeError:
            # An ill-conditioned (but converged) system: the estimate stands, without
            # covariances.
            pose_covs = lm_covs = None

    return SmootherResult(
        converged=converged,
        message=message,
        trajectory=traj,
        pose_covs=pose_covs,
        landmark_ids=lm_ids,
        landmark_positions=lm_pos,
        landmark_covs=lm_covs,
        excluded_ids=np.array(sorted(excluded), dtype=np.int64),
        dead_reckoning=dr,
        initial_error=initial_error,
        final_error=final_error,
        iterations=iterations,
        n_bearings=n_bearings,
        solve_time_s=time.perf_counter() - t_start,
    )


def _optimizer(gtsam, graph, initial, cfg: SmootherConfig):
    if cfg.optimizer == "lm":
        params = gtsam.LevenbergMarquardtParams()
        params.setlambdaInitial(cfg.lambda_initial)
        params.setlambdaUpperBound(cfg.lambda_upper_bound)
        _set_common(params, cfg)
        return gtsam.LevenbergMarquardtOptimizer(graph, initial, params)
    params = gtsam.DoglegParams()
    _set_common(params, cfg)
    return gtsam.DoglegOptimizer(graph, initial, params)


def _solved_odometry(values, n_steps: int, dt: float) -> np.ndarray:
    """``(T, 2)`` the ``(v, omega)`` that eq. 2 turns into each solved increment: omega
    from the heading change, v from the displacement along the new heading (as the env
    inverts the achieved motion)."""
    from gtsam.symbol_shorthand import X

    out = np.empty((n_steps, 2))
    for t in range(n_steps):
        rel = values.atPose2(X(t)).between(values.atPose2(X(t + 1)))
        dphi = rel.theta()
        out[t] = (rel.x() * np.cos(dphi) + rel.y() * np.sin(dphi)) / dt, dphi / dt
    return out


def _first_paragraph(text: str) -> str:
    """The first paragraph of a GTSAM exception's text on one line: that of an
    IndeterminateSystemException names the variable ("... near variable 77...90
    (Symbol: l2).") and then runs to a blank line, an essay and a link, which broke the
    one-line messages of ``compare.md``'s list of unconverged episodes."""
    return " ".join(text.strip().split("\n\n")[0].split())


def _set_common(params, cfg: SmootherConfig) -> None:
    params.setMaxIterations(int(cfg.max_iterations))
    params.setRelativeErrorTol(cfg.relative_error_tol)
    params.setAbsoluteErrorTol(cfg.absolute_error_tol)


def _pose_tuple(pose) -> tuple[float, float, float]:
    return float(pose.x()), float(pose.y()), float(pose.theta())


def _odometry_covariances(
    odometry: np.ndarray, dt: float, cfg: SmootherConfig, noise_at: np.ndarray | None = None
) -> np.ndarray:
    """``(T, 3, 3)`` covariance of each eq. 2 increment in the frame of its end pose,
    where ``BetweenFactorPose2`` measures its error (the local coordinates of the measured
    increment). There the increment is ``(v dt, 0, omega dt)``: a speed error moves it
    along x, a turn error along y (by ``v dt^2``) and in heading. The stds
    ``frac * |value| + const`` take the values of ``noise_at`` ``(T, 2)`` (default: the
    measured ``odometry``)."""
    v = odometry[:, 0]
    at = odometry if noise_at is None else noise_at
    sv = cfg.speed_noise_frac * np.abs(at[:, 0]) + cfg.speed_noise_mps
    so = cfg.turn_noise_frac * np.abs(at[:, 1]) + cfg.turn_noise_radps
    j = np.zeros((odometry.shape[0], 3, 2))
    j[:, 0, 0] = dt
    j[:, 1, 1], j[:, 2, 1] = v * dt * dt, dt
    cov = np.einsum("tij,tj,tkj->tik", j, np.stack([sv * sv, so * so], axis=1), j)
    cov[:, [0, 1, 2], [0, 1, 2]] += np.array([cfg.floor_sigma_m**2, cfg.floor_sigma_m**2, cfg.floor_sigma_rad**2])
    return cov


def _flung_landmarks(
    traj: np.ndarray,
    lm_ids: np.ndarray,
    lm_pos: np.ndarray,
    pose_index: np.ndarray,
    obs_ids: np.ndarray,
    limit_m: float,
) -> np.ndarray:
    """Ids of solved landmarks farther than ``limit_m`` from every pose that saw them."""
    far = []
    for lid, p in zip(lm_ids, lm_pos):
        seen = traj[pose_index[obs_ids == lid], :2]
        if np.min(np.hypot(*(seen - p).T)) > limit_m:
            far.append(int(lid))
    return np.array(far, dtype=np.int64)
