"""The contract every SLAM estimator in ``filter`` meets, so the runner can drive any.

A filter works in its own frame, anchored at the robot's start pose (paper eq. 1: the
robot starts at ``[0, 0, 0]``). Only the runner and the scorer know the world frame.

One step of an episode is ``predict(odometry, dt_s)`` then ``update(detections)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Protocol

import numpy as np

from envs.camera import CameraModel
from filter.measurements import Detections

#: ``UpdateResult.associations`` codes for detections not paired with a known landmark.
NEW_LANDMARK = -1  #: the detection started a new landmark (or a near/far pair)
AMBIGUOUS = -2  #: inside the hysteresis band (gamma1 <= eta <= gamma2): used for nothing
APPEARANCE_REJECTED = -3  #: passed the bearing gate but failed the image-quality gate

#: The ``diagnostics()`` keys every filter must record: the episode's impoverishment scores
#: (``scenarios.scoring``) are read off them.
REQUIRED_DIAGNOSTICS = ("ess_ratio", "unique_ancestor_ratio", "landmark_diversity")


@dataclass(frozen=True)
class UpdateResult:
    """What one ``update`` did with a frame's detections.

    Attributes:
        associations: ``(K,)`` int64; for detection ``k`` the id of the landmark it was
            associated with (>= 0), or one of ``NEW_LANDMARK``, ``AMBIGUOUS``,
            ``APPEARANCE_REJECTED``.
        quality: ``(K,)`` float64 in [0, 1]; the image quality ``Q`` used for detection
            ``k`` (1 where appearance was not used).
        created_ids: ``(C,)`` int64, ids of the landmarks created in this update.
        deleted_ids: ``(D,)`` int64, ids of the landmarks removed in this update.
        ancestors: ``(N,)`` int64: particle ``n`` after the update descends from particle
            ``ancestors[n]`` before it (the update's resamplings composed); None when it
            did not resample. ``filter.genealogy.AncestryTracker`` reads it.
    """

    associations: np.ndarray
    quality: np.ndarray
    created_ids: np.ndarray
    deleted_ids: np.ndarray
    ancestors: np.ndarray | None = None


@dataclass(frozen=True)
class MapEstimate:
    """The filter's point estimate, in the filter frame (metres, radians).

    Attributes:
        pose_mean: ``(3,)`` ``[x, y, phi]``, heading averaged on the circle, wrapped.
        pose_cov: ``(3, 3)`` covariance of the pose (heading part from wrapped residuals).
        landmark_ids: ``(L,)`` int64, ids of the active landmarks (stable over a run), in
            an order of the filter's choosing (``ParticleFilter``: ascending; FastSLAM
            2.0: its slots'); the other fields follow it. Match by id, not position.
        landmark_means: ``(L, 2)`` landmark position means.
        landmark_covs: ``(L, 2, 2)`` landmark position covariances.
    """

    pose_mean: np.ndarray
    pose_cov: np.ndarray
    landmark_ids: np.ndarray
    landmark_means: np.ndarray
    landmark_covs: np.ndarray


@dataclass(frozen=True)
class ParticleSnapshot:
    """The particle cloud for plots and videos, in the filter frame.

    Attributes:
        pose: ``(N, 3)`` particle poses.
        landmarks: ``(N, L, 2)`` particle landmark positions of the active landmarks
            (for an EKF-per-particle filter, the per-particle means).
        landmark_ids: ``(L,)`` int64, in an order of the filter's choosing, as
            ``MapEstimate``'s (not necessarily the same).
        weights: ``(N,)`` normalised weights (sum 1).
    """

    pose: np.ndarray
    landmarks: np.ndarray
    landmark_ids: np.ndarray
    weights: np.ndarray


class SlamFilter(Protocol):
    """What the runner needs of an estimator (particle filter, FastSLAM 2.0, ...)."""

    def predict(self, odometry: np.ndarray, dt_s: float) -> None:
        """Propagate by measured odometry ``(v [m/s], omega [rad/s])``, shape ``(2,)``."""

    def update(self, detections: Detections, true_ids: np.ndarray | None = None) -> UpdateResult:
        """Associate, weight, resample and manage the map with one frame's detections.

        ``true_ids`` ``(K,)``: the env landmark behind each detection (-1 for none), as
        the measurement source knows it; read only by filters configured to associate
        by it (``FilterConfig.association = "known"``), ignored by the others.

        A filter that resamples reports it in ``UpdateResult.ancestors``: the runner's
        ancestry depth takes None for "did not resample".
        """

    def estimate(self) -> MapEstimate:
        """The current point estimate."""

    def snapshot(self) -> ParticleSnapshot:
        """The current particle cloud (also before the first update: the runner reads its
        particle count from it before an episode starts)."""

    def diagnostics(self) -> Mapping[str, np.ndarray]:
        """Per-step diagnostics recorded so far, each a ``(T,)`` array (one per update).

        Keys: ``ess_ratio``, ``unique_ancestor_ratio``, ``landmark_diversity`` (mean over
        active landmarks of distinct particle values / N; NaN with no landmark),
        ``position_spread_m``, ``heading_spread_rad``, ``n_landmarks``, ``resampled``
        (0/1), ``weight_underflow`` (0/1: every weight underflowed and the step recovered).
        The runner needs ``REQUIRED_DIAGNOSTICS`` (the impoverishment scores), each key
        there from construction on (a ``(0,)`` array before the first update: it checks
        them before an episode starts), and logs every key, these and any other, as
        ``diag_<key>``.
        """


def check_true_ids(true_ids: np.ndarray | None, k_count: int) -> np.ndarray:
    """``update``'s ``true_ids`` for known association, checked: ``(K,)`` int64.

    Raises:
        ValueError: missing, not ``(K,)`` integers, or an id below -1 (the one "none").
    """
    if true_ids is None:
        raise ValueError('association="known" needs update(detections, true_ids=...)')
    ids = np.asarray(true_ids)
    if ids.shape != (k_count,) or (ids.size and ids.dtype.kind not in "iu"):
        raise ValueError(f"true_ids must be ({k_count},) integers, got shape {ids.shape} dtype {ids.dtype}")
    if ids.size and ids.min() < -1:
        raise ValueError(f"true_ids must be env landmark ids >= 0, or -1 for none; got {int(ids.min())}")
    if ids.size and ids.dtype.kind == "u" and ids.max() > np.iinfo(np.int64).max:
        # Cast to int64 below, 2**64 - 1 would become -1, "none".
        raise ValueError(f"true_ids must be env landmark ids within int64, got {int(ids.max())}")
    return ids.astype(np.int64)


def check_filter_arguments(config: object, config_type: type, camera: object, rng: object) -> None:
    """The constructor checks every estimator shares: ``TypeError`` naming a wrong argument."""
    if not isinstance(config, config_type):
        raise TypeError(f"config must be a {config_type.__name__}, got {type(config).__name__}")
    if not isinstance(camera, CameraModel):
        raise TypeError(f"camera must be a CameraModel, got {type(camera).__name__}")
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
