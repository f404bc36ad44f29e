"""The joint-state particle filter for bearing-only SLAM: standard and Kwok-Rad modified.

One class; ``FilterConfig`` switches every modification (see ``filter.config``). A step is
``predict(odometry, dt_s)`` (eq. 2) then ``update(detections)``:

1. sub-sample the particles; predict every active landmark's bearing and range from it:
   the fraction of the sub-sample that sees a landmark (in the field of view, within
   ``camera.max_range_m``) decides whether it is predicted visible;
2. associate (``filter.association``): ``eta`` against the landmarks, appearance ``Q``
   of each bearing-accepted pairing (Wang-Bovik UIQI of the stored template against the
   detection's), greedy one-to-one assignment with hysteresis; between the two members
   of a near/far pair, the one with the larger marginal likelihood is associated
   (``association="known"``, a baseline: the source's true ids decide, ``known_gates``
   what the gates still do);
3. weight by eq. 6 in the wrapped innovation, ``log w += Q^e * loglik`` (``e`` = 1 with
   ``quality_exponent``), and resample: once after all measurements (batch) or after
   each (sequential; with ``sequential_reassociation`` each measurement is associated
   alone, step 2, in the frame's order, against the particles the earlier ones'
   resamplings left);
4. after resampling, BLX-α crossover of all landmark particles (§4.1);
5. initialise a landmark (single or near/far pair) for every ``NEW_LANDMARK`` detection;
6. map management on the predicted-visible landmarks (hit count / Gambler's Ruin);
7. collectors record the step.

Everything is in the filter frame (the robot's start pose is ``[0, 0, 0]``), metres and
radians, bearings positive left (``envs.camera``).
"""

from __future__ import annotations

from typing import Mapping, NamedTuple, Sequence

import numpy as np

from envs.camera import CameraModel, wrap_angle
from filter import association as assoc
from filter.collectors import Collector, StepRecord, collectors_with, summary, unique_ancestor_ratio
from filter.config import FilterConfig
from filter.crossover import crossover_landmarks
from filter.initialisation import RangeGuess, landmark_particles
from filter.interface import MapEstimate, ParticleSnapshot, UpdateResult, check_filter_arguments, check_true_ids
from filter.map_management import deletions, update_capital
from filter.measurements import Detections, check_in_field_of_view
from filter.motion import OdometryNoise, check_odometry, propagate
from filter.resampling import effective_sample_size, normalise_log_weights, shift_log_weights, trusted_resampler
from filter.state import LandmarkBook, ParticleState
from filter.vision.quality import uiqi_rows


class DetectionOutcome(NamedTuple):
    """What one update decided for each of its ``K`` detections.

    Attributes:
        code: ``(K,)`` int64, 0 when associated, else ``NEW_LANDMARK``, ``AMBIGUOUS`` or
            ``APPEARANCE_REJECTED``.
        slot: ``(K,)`` int64 landmark slot associated (and weighted), -1 if none.
        tied_slot: ``(K,)`` int64 slot of the associated landmark's pair partner when the
            detection did not decide between the two (both are hits for map management),
            -1 if none.
        quality: ``(K,)`` ``Q`` of the pairing weighted, the best rejected pairing's for
            ``APPEARANCE_REJECTED``, else 1 (1 throughout when appearance is not in use).
    """

    code: np.ndarray
    slot: np.ndarray
    tied_slot: np.ndarray
    quality: np.ndarray


class ParticleFilter:
    """Joint-state PF (pose and every landmark per particle) meeting ``SlamFilter``.

    Args:
        config: the filter's switches and parameters.
        camera: the camera model (field of view, range, strip height for templates).
        rng: the only source of randomness.
        collectors: diagnostics of your own beside the default ones, each a fresh
            ``filter.collectors.Collector`` (``collectors_with``).

    Besides the ``SlamFilter`` methods: ``landmark_diversity()`` (per-landmark distinct
    particle values / N, aligned with ``estimate().landmark_ids``), ``landmark_book()``
    (pair partners, capital, quality, creation step), ``pair_ranges_m`` (the near/far
    pseudo-range centres, metres), ``config``, ``camera``.
    """

    def __init__(self, config: FilterConfig, camera: CameraModel, rng: np.random.Generator,
                 collectors: Sequence[Collector] = ()) -> None:
        check_filter_arguments(config, FilterConfig, camera, rng)
        self.config = config
        self.camera = camera
        self._rng = rng
        self._uses_quality = config.appearance_gate or config.quality_exponent
        template_shape = (camera.height_px, config.template_width_px) if self._uses_quality else None
        self._state = ParticleState(config.n_particles, config.initial_capacity, template_shape, config.track_diversity)
        self._resampler = trusted_resampler(config.resampling)
        self._noise = OdometryNoise.of(config)
        r = camera.max_range_m
        self._guesses = (
            (RangeGuess(config.near_range_frac * r, config.near_spread_frac * r),
             RangeGuess(config.far_range_frac * r, config.far_spread_frac * r))
            if config.initialisation == "pair"
            else (RangeGuess(config.single_range_frac * r, config.single_spread_frac * r),)
        )
        self._collectors = collectors_with(collectors)
        self._step = 0
        self._next_id = 0

    # ------------------------------------------------------------------ predict
    def predict(self, odometry: np.ndarray, dt_s: float) -> None:
        """Propagate every particle by eq. 2 with measured ``(v m/s, omega rad/s)``.

        Args:
            odometry: ``(2,)`` measured ``(v [m/s], omega [rad/s])``.
            dt_s: time step, seconds.

        Raises:
            ValueError: odometry not a finite numeric ``(2,)`` array or beyond
                ``filter.motion.MAX_ODOMETRY`` in magnitude, or ``dt_s`` not a number in
                ``(0, MAX_DT_S]``.
        """
        v, w, dt = check_odometry(odometry, dt_s)
        propagate(self._state.pose, v, w, dt, self._noise, self._rng)

    # ------------------------------------------------------------------- update
    def update(self, detections: Detections, true_ids: np.ndarray | None = None) -> UpdateResult:
        """Associate, weight, resample, cross over, initialise and manage the map.

        Args:
            detections: the frame's detections.
            true_ids: ``(K,)`` integer env landmark id behind each detection (-1 for
                none); required with ``association="known"``, ignored otherwise.

        Raises:
            TypeError: ``detections`` is not a ``Detections``.
            ValueError: a bearing outside the camera's field of view (by more than
                ``measurements.FOV_TOLERANCE_SIGMAS`` sigma); the templates' ``(H, T)`` differ from
                ``(camera.height_px, config.template_width_px)`` while appearance is in
                use; ``true_ids`` missing, not ``(K,)`` integers or holding an id below -1
                under known association.
        """
        if not isinstance(detections, Detections):
            raise TypeError(f"update expects Detections, got {type(detections).__name__}")
        cfg, st = self.config, self._state
        k_count = len(detections)
        known = check_true_ids(true_ids, k_count) if cfg.association == "known" else None
        if self._uses_quality and k_count and detections.templates.shape[1:] != st.template_shape:
            raise ValueError(
                f"detection templates have (H, T) = {detections.templates.shape[1:]}, expected "
                f"{st.template_shape} (camera.height_px, FilterConfig.template_width_px)"
            )
        # Wrapped once here: every later innovation is a difference of wrapped angles.
        bearing = wrap_angle(np.asarray(detections.bearing_rad, dtype=np.float64))
        check_in_field_of_view(bearing, np.asarray(detections.sigma_rad, dtype=np.float64), self.camera)
        variance = (np.asarray(detections.sigma_rad, dtype=np.float64) * cfg.sigma_inflation) ** 2
        # A variance that underflowed to 0 gives inf here and -inf/NaN log-likelihoods,
        # caught as a total underflow by the weighting.
        with np.errstate(divide="ignore"):
            half_precision = 0.5 / variance
        slots = st.active_slots()

        reassociate = cfg.sequential_reassociation and k_count > 0
        if reassociate:
            outcome, visible_slots, weighting = self._reassociate_sequentially(
                detections.templates, bearing, variance, half_precision, slots, known
            )
        else:
            frame, cand, visible, quality = self._associate(
                detections.templates, bearing, variance, half_precision, slots, known
            )
            outcome, visible_slots = self._frame_outcome(frame, cand, quality), cand[visible]
        pairs = np.flatnonzero(outcome.slot >= 0)
        pair_slots, pair_q = outcome.slot[pairs], outcome.quality[pairs]
        if not reassociate:
            weighting = self._weight_and_resample(bearing[pairs], half_precision[pairs], pair_slots, pair_q)
        ess, ancestors, underflow = weighting
        associations = outcome.code.copy()
        associations[pairs] = st.ids[pair_slots]
        tied = outcome.tied_slot[pairs]
        hit_slots = np.concatenate([pair_slots, tied[tied >= 0]])
        hit_q = np.concatenate([pair_q, pair_q[tied >= 0]])
        if reassociate:
            # Each associated landmark was predicted visible in its own association.
            visible_slots = np.union1d(visible_slots, hit_slots)
        if cfg.template_refresh and st.templates is not None:
            # After weighting: this frame's Q compared with the sighting before.
            st.templates[pair_slots] = detections.templates[pairs]

        if ancestors is not None and cfg.crossover:
            index, changed = crossover_landmarks(st.lm, slots, cfg.crossover_alpha, cfg.crossover_prob, self._rng)
            st.mark_moved(slots, index, changed)

        created = self._initialise(detections, np.flatnonzero(outcome.code == assoc.NEW_LANDMARK), known)
        deleted = self._manage_map(visible_slots, hit_slots, hit_q)

        st.count_distinct()
        self._record(ess, ancestors, underflow)
        self._step += 1

        return UpdateResult(
            associations=associations,
            quality=outcome.quality,
            created_ids=created,
            deleted_ids=deleted,
            ancestors=ancestors,
        )

    def _associate(
        self,
        templates: np.ndarray,
        bearing: np.ndarray,
        variance: np.ndarray,
        half_precision: np.ndarray,
        slots: np.ndarray,
        known: np.ndarray | None,
        taken_slots: np.ndarray | None = None,
    ) -> tuple[assoc.FrameAssociation, np.ndarray, np.ndarray, np.ndarray]:
        """Associate the frame against the landmarks any sub-sample particle sees
        (by ``eta`` and the gates, or by the true ids ``known``).

        ``templates`` ``(K, H, T)`` are the detections' (read only when appearance is in
        use). ``taken_slots``: landmark slots already taken this frame (with their pair
        partners), which none of these detections may take
        (``FilterConfig.sequential_reassociation``); None: none.

        Returns:
            ``(frame, cand, visible, quality)``: the association over candidate columns,
            ``cand`` ``(W,)`` their slots, ``visible`` ``(W,)`` predicted-visible mask,
            ``quality`` ``(K, W)`` pairing ``Q`` (NaN where not computed).
        """
        cfg, st = self.config, self._state
        k_count = bearing.size
        # Under known association: which detections' true ids have a live landmark.
        mapped = None if known is None else np.isin(known, st.true_id[slots])
        if slots.size:
            sub = assoc.stratified_subsample(st.n, cfg.subsample_size, self._rng)
            # (A, S): a column gather over the rows up to the last active one, then a row
            # gather (faster than one gather of A x S scattered elements).
            sight = assoc.sight_lines(st.pose[sub], np.take(st.lm[: st.active_end()], sub, axis=1)[slots])
            fraction = np.count_nonzero(self.camera.sees(sight.bearing, sight.range2), axis=1) / sub.size
            keep = fraction > 0.0
        if slots.size == 0 or not np.any(keep):
            empty = np.zeros(0, dtype=np.int64)
            frame = self._assign(
                np.zeros((k_count, 0)), np.zeros(0, bool), np.ones((k_count, 0), bool), empty,
                known, empty, np.zeros((k_count, 0), bool), mapped,
            )
            if slots.size and k_count and self._tests_all_landmarks(known):
                frame = self._block_new_near_unseen(frame, bearing, variance, sight, slots)
            return frame, empty, np.zeros(0, bool), np.full((k_count, 0), np.nan)
        cand = slots
        unseen = None
        if not np.all(keep):
            if k_count and self._tests_all_landmarks(known):
                unseen = (sight.landmarks(~keep), slots[~keep])
            cand, fraction = slots[keep], fraction[keep]
            sight = sight.landmarks(keep)
        visible = fraction >= cfg.visible_fraction
        if k_count == 0:  # nothing to associate; map management still needs `visible`
            none = np.zeros(0, dtype=np.int64)
            return assoc.FrameAssociation(landmark=none, code=none), cand, visible, np.zeros((0, cand.size))
        mean_bearing = None
        if cfg.association == "nearest" or (cfg.association == "diversified" and not cfg.diversified_rescue):
            mean_bearing = self._mean_state_bearings(cand)
        # Gate γ2 is the largest eta that decides anything (assign); known association
        # compares the eta of any pairing.
        cutoff = cfg.gate_new if known is None else None
        eta = assoc.eta_from_sight(
            bearing, variance, sight, mean_bearing if cfg.association == "nearest" else None, cutoff=cutoff
        )

        quality = np.full(eta.shape, np.nan)
        same_id = None if known is None else (st.true_id[cand][None, :] == known[:, None]) & (known[:, None] >= 0)
        if self._uses_quality:
            # Q of every pairing that may be associated (and weighted by w^Q).
            pairable = same_id if known is not None else eta < cfg.gate_accept
            ks, ws = np.nonzero(pairable & visible[None, :])
            # Both sides were checked when they entered (Detections validates its templates).
            pixels = st.template_shape[0] * st.template_shape[1]
            quality[ks, ws] = uiqi_rows(
                st.templates[cand[ws]].reshape(ks.size, pixels), templates[ks].reshape(ks.size, pixels)
            )
        appearance_ok = (
            ~(quality < cfg.appearance_threshold)
            if cfg.appearance_gate and known is None
            else np.ones(eta.shape, dtype=bool)
        )
        partner_col = np.full(cand.size, -1, dtype=np.int64)
        paired = np.flatnonzero(st.partner[cand] >= 0)
        if paired.size:
            col_of_slot = np.full(st.capacity, -1, dtype=np.int64)
            col_of_slot[cand] = np.arange(cand.size)
            partner_col[paired] = col_of_slot[st.slots_of(st.partner[cand[paired]])]
        taken = None
        if taken_slots is not None and taken_slots.size:
            taken = np.isin(cand, taken_slots)
            if known is not None and cfg.known_gates != "hysteresis":
                # assign_known takes every landmark of the detection's true id, also when
                # the taken one is no candidate now (no sub-sample particle sees it).
                ids = st.true_id[cand]
                taken |= np.isin(ids, st.true_id[taken_slots]) & (ids >= 0)
        frame = self._assign(eta, visible, appearance_ok, partner_col, known, st.true_id[cand], same_id, mapped, taken)
        frame = self._pick_pair_members(
            frame, partner_col, eta, visible, appearance_ok, bearing, half_precision, sight.bearing, st.log_weights[sub]
        )
        if cfg.association == "diversified" and not cfg.diversified_rescue:
            # Rescued: associated although eta at the mean state is not below γ1.
            eta_mean = assoc.eta_from_sight(bearing, variance, sight, mean_bearing)
            ks = np.flatnonzero(frame.landmark >= 0)
            rescued = ks[eta_mean[ks, frame.landmark[ks]] >= cfg.gate_accept]
            frame = frame.unused(self._rescued_to_drop(frame, rescued, cand))
        if unseen is not None:
            frame = self._block_new_near_unseen(frame, bearing, variance, *unseen)
        return frame, cand, visible, quality

    def _tests_all_landmarks(self, known: np.ndarray | None) -> bool:
        """``new_landmark_test="all"`` applies: the gates decide new landmarks (not the
        true ids; the config refuses ``all`` with known association anyway)."""
        return self.config.new_landmark_test == "all" and known is None

    def _block_new_near_unseen(
        self,
        frame: assoc.FrameAssociation,
        bearing: np.ndarray,
        variance: np.ndarray,
        sight: assoc.SightLines,
        unseen_slots: np.ndarray,
    ) -> assoc.FrameAssociation:
        """``new_landmark_test="all"`` (§5.1 as written: ``eta > gamma2`` for every
        landmark): a ``NEW_LANDMARK`` detection whose ``eta`` is ``<= gate_new`` against
        any of the active landmarks no sub-sample particle sees (``unseen_slots``
        ``(U,)``, their sub-sample ``sight`` lines) is left ``AMBIGUOUS`` and unused.
        The same ``eta`` and sigma^2 as the association mode's; the ``cutoff`` makes an
        entry +inf only when it provably exceeds ``gate_new``, so the test is exact. No
        random draw."""
        cfg = self.config
        new = frame.code == assoc.NEW_LANDMARK
        if not np.any(new):
            return frame
        ks = np.flatnonzero(new)
        mean_bearing = self._mean_state_bearings(unseen_slots) if cfg.association == "nearest" else None
        eta = assoc.eta_from_sight(bearing[ks], variance[ks], sight, mean_bearing, cutoff=cfg.gate_new)
        return frame.unused(ks[(eta <= cfg.gate_new).any(axis=1)])

    def _mean_state_bearings(self, cand: np.ndarray) -> np.ndarray:
        """``(W,)`` predicted bearings of landmark slots ``cand`` from the weighted mean
        pose, each at its weighted mean position (§5.1)."""
        st = self._state
        w, _ = normalise_log_weights(st.log_weights)
        pose_mean = self._pose_mean(w)
        lm_mean = st.lm[cand] @ w
        bearing, _ = assoc.predicted_bearings(pose_mean[None, :], np.stack([lm_mean.real, lm_mean.imag], axis=1))
        return bearing

    def _rescued_to_drop(
        self, frame: assoc.FrameAssociation, rescued: np.ndarray, cand: np.ndarray
    ) -> np.ndarray:
        """Which of the rescued associations (detection indices ``rescued``)
        ``diversified_rescue=False`` leaves unused: all of them. ``frame`` and ``cand``
        (the columns' slots) are there for a subclass that chooses by landmark. With
        ``sequential_reassociation`` each detection is associated alone, so ``frame``
        holds that one detection and ``rescued`` is ``[0]`` or empty."""
        return rescued

    def _assign(
        self,
        eta: np.ndarray,
        visible: np.ndarray,
        appearance_ok: np.ndarray,
        partner_col: np.ndarray,
        known: np.ndarray | None,
        column_true_ids: np.ndarray,
        same_id: np.ndarray | None,
        mapped: np.ndarray | None,
        taken: np.ndarray | None = None,
    ) -> assoc.FrameAssociation:
        """The frame's association over the ``W`` candidate columns: by the gates
        (``assign``), or under known association by the true ids ``known`` as
        ``known_gates`` says.

        ``column_true_ids`` ``(W,)``, ``same_id`` ``(K, W)`` (detection and column share a
        true id) and ``mapped`` ``(K,)`` (some live landmark has the detection's true id)
        are read only under known association. ``taken`` ``(W,)``: columns earlier
        detections of the frame took (None: none).
        """
        cfg = self.config
        if known is None:
            return assoc.assign(eta, visible, appearance_ok, partner_col, cfg.gate_accept, cfg.gate_new, taken)
        if cfg.known_gates == "hysteresis":
            frame = assoc.assign(
                np.where(same_id, eta, np.inf), visible, appearance_ok, partner_col, cfg.gate_accept, cfg.gate_new,
                taken,
            )
            # A spurious edge starts nothing.
            return assoc.FrameAssociation(landmark=frame.landmark, code=np.where(known < 0, assoc.AMBIGUOUS, frame.code))
        gate = cfg.gate_accept if cfg.known_gates == "accept" else np.inf
        return assoc.assign_known(known, column_true_ids, visible, mapped, eta, gate, taken)

    def _pick_pair_members(
        self,
        frame: assoc.FrameAssociation,
        partner_col: np.ndarray,
        eta: np.ndarray,
        visible: np.ndarray,
        appearance_ok: np.ndarray,
        bearing: np.ndarray,
        half_precision: np.ndarray,
        sub_bearing: np.ndarray,
        sub_log_weights: np.ndarray,
    ) -> assoc.FrameAssociation:
        """Decide between two pair members that both pass the gates (§6-7).

        The member with the larger marginal likelihood of the bearing,
        ``log sum_n w_n p(z | particle n)`` (estimated on the association sub-sample, whose
        predicted bearings ``sub_bearing`` ``(W, S)`` are at hand), is associated and
        weighted. A round of the pair's Gambler's-Ruin game is only played when that
        evidence is strong — the log ratio exceeds ``pair_decision_margin`` (3: a Bayes
        factor of ~20) — because before parallax both members explain the bearing about
        equally; the partner then counts as seen (``undecided_partner``) instead of losing
        capital by chance.
        """
        ks = np.flatnonzero(frame.landmark >= 0)
        if ks.size == 0:
            return frame
        ws = frame.landmark[ks]
        ps = partner_col[ws]
        both = ps >= 0
        both[both] = (eta[ks[both], ps[both]] < self.config.gate_accept) & visible[ps[both]] & appearance_ok[ks[both], ps[both]]
        if not np.any(both):
            return frame
        ks, ws, ps = ks[both], ws[both], ps[both]
        cols = np.concatenate([ws, ps])
        twice = np.concatenate([ks, ks])
        nu = assoc.circle_distance(bearing[twice], sub_bearing[cols].T)
        lw = sub_log_weights[:, None] - nu * nu * half_precision[twice]
        top = lw.max(axis=0)
        with np.errstate(invalid="ignore", divide="ignore"):
            evidence = top + np.log(np.exp(lw - top).sum(axis=0))
            gain = evidence[ks.size :] - evidence[: ks.size]  # > 0: the partner explains z better
        # No evidence either way (every sub-sample weight zero, log weight -inf): a tie.
        gain[np.isnan(gain)] = 0.0
        landmark = frame.landmark.copy()
        landmark[ks] = np.where(gain > 0.0, ps, ws)
        undecided = np.full(frame.landmark.shape, -1, dtype=np.int64)
        tie = np.abs(gain) <= self.config.pair_decision_margin
        undecided[ks[tie]] = np.where(gain[tie] > 0.0, ws[tie], ps[tie])
        return assoc.FrameAssociation(landmark=landmark, code=frame.code, undecided_partner=undecided)

    def _log_likelihood(
        self,
        bearing: np.ndarray,
        half_precision: np.ndarray,
        slots: np.ndarray,
        q: np.ndarray,
        ancestors: np.ndarray | None = None,
    ) -> np.ndarray:
        """``(P, N)`` eq. 6 log-likelihoods (constant dropped) of ``P`` pairings, times ``Q``.

        ``half_precision`` is ``1 / (2 sigma^2)`` of each pairing's bearing. With
        ``ancestors`` ``(N,)``, of the particles the state would hold after resampling by
        them (read through the index; the state itself is not changed).
        """
        st = self._state
        if ancestors is None:
            pose, lm = st.pose, st.lm[slots]
        else:
            pose, lm = st.pose[ancestors], np.take(st.lm[slots], ancestors, axis=1)
        nu = assoc.bearing_innovation(bearing, pose, lm)
        scale = -half_precision * q if self.config.quality_exponent else -half_precision
        with np.errstate(invalid="ignore"):  # 0 * inf from an underflowed variance
            return nu * nu * scale[:, None]

    def _weight_and_resample(
        self, bearing: np.ndarray, half_precision: np.ndarray, slots: np.ndarray, q: np.ndarray
    ) -> tuple[float, np.ndarray | None, bool]:
        """Weight by the associated measurements and resample (batch or sequential).

        Returns:
            ``(min ESS/N, composed ancestors or None if never resampled, underflow)``.
        """
        cfg, st = self.config, self._state
        n = st.n
        if slots.size == 0:
            w, _ = normalise_log_weights(st.log_weights)
            return effective_sample_size(w) / n, None, False
        ll = self._log_likelihood(bearing, half_precision, slots, q)
        groups = [np.arange(slots.size)] if cfg.batch_update else [np.array([i]) for i in range(slots.size)]
        ess_min, ancestors, underflow = 1.0, None, False
        for g in groups:
            if ancestors is not None:
                ll[g] = self._log_likelihood(bearing[g], half_precision[g], slots[g], q[g], ancestors)
            ess, idx = self._weigh(ll[g].sum(axis=0))
            if ess is None:
                # No particle kept any weight: an ESS of 0, whatever the uniform reset gives.
                underflow, ess_min = True, 0.0
                continue
            ess_min = min(ess_min, ess)
            if idx is not None:
                ancestors = idx if ancestors is None else ancestors[idx]
        if ancestors is not None:
            # One gather by the composed ancestors, however many times the sequential
            # update resampled: copying the whole joint state is the costly part.
            log_w = st.log_weights
            st.resample(ancestors)
            st.log_weights = log_w
        return ess_min, ancestors, underflow

    def _frame_outcome(
        self, frame: assoc.FrameAssociation, cand: np.ndarray, quality: np.ndarray
    ) -> DetectionOutcome:
        """The per-detection outcome of a frame's association ``frame`` over the candidate
        slots ``cand`` ``(W,)``, with the pairings' ``quality`` ``(K, W)``."""
        k_count = frame.code.size
        pairs = np.flatnonzero(frame.landmark >= 0)
        slot = np.full(k_count, -1, dtype=np.int64)
        slot[pairs] = cand[frame.landmark[pairs]]
        tied_slot = np.full(k_count, -1, dtype=np.int64)
        tied = pairs[frame.undecided_partner[pairs] >= 0]
        tied_slot[tied] = cand[frame.undecided_partner[tied]]
        q = np.ones(k_count)
        if self._uses_quality and cand.size:
            q[pairs] = quality[pairs, frame.landmark[pairs]]
            rejected = np.flatnonzero(frame.code == assoc.APPEARANCE_REJECTED)
            # Only the pairings the gate refused: one that passed it but whose landmark
            # another detection took is no rejection (each rejected row has one refused).
            refused = quality[rejected]
            refused[~(refused < self.config.appearance_threshold)] = np.nan
            q[rejected] = np.nanmax(refused, axis=1)
        return DetectionOutcome(code=frame.code, slot=slot, tied_slot=tied_slot, quality=q)

    def _reassociate_sequentially(
        self,
        templates: np.ndarray,
        bearing: np.ndarray,
        variance: np.ndarray,
        half_precision: np.ndarray,
        slots: np.ndarray,
        known: np.ndarray | None,
    ) -> tuple[DetectionOutcome, np.ndarray, tuple[float, np.ndarray | None, bool]]:
        """The sequential update with ``sequential_reassociation``, for ``K >= 1``
        detections: each, in the frame's order, associated alone against the particles as
        the detections before it left them, the landmarks they took (and their pair
        partners) excluded; each associated detection weighted and resampled as the
        sequential update does (the state gathered after each resampling, so that the next
        association reads it).

        Returns:
            ``(outcome, visible_slots, (min ESS/N, composed ancestors or None,
            underflow))``: each detection's outcome, and the landmark slots the first
            detection's association predicted visible (on the particles before any
            resampling; map management adds the slots later detections took).
        """
        st = self._state
        k_count = bearing.size
        alone: list[DetectionOutcome] = []  # each detection's, associated alone
        taken: list[int] = []
        ess_min, ancestors, underflow, any_weighted = 1.0, None, False, False
        for k in range(k_count):
            one = slice(k, k + 1)
            f, c, visible_k, q = self._associate(
                templates[one], bearing[one], variance[one], half_precision[one], slots,
                None if known is None else known[one], np.array(taken, dtype=np.int64),
            )
            if k == 0:
                visible_slots = c[visible_k]
            outcome = self._frame_outcome(f, c, q)
            alone.append(outcome)
            slot = int(outcome.slot[0])
            if slot < 0:
                continue
            taken.append(slot)
            if st.partner[slot] >= 0:
                taken.extend(st.slots_of(st.partner[[slot]]).tolist())
            ll = self._log_likelihood(bearing[one], half_precision[one], outcome.slot, outcome.quality)
            any_weighted = True
            ess, idx = self._weigh(ll[0])
            if ess is None:  # an ESS of 0, as in _weight_and_resample
                underflow, ess_min = True, 0.0
                continue
            ess_min = min(ess_min, ess)
            if idx is not None:
                ancestors = idx if ancestors is None else ancestors[idx]
                st.resample(idx)  # gathered now: the next association reads the particles
        if not any_weighted:
            w, _ = normalise_log_weights(st.log_weights)
            ess_min = effective_sample_size(w) / st.n
        combined = DetectionOutcome(*(np.concatenate(field) for field in zip(*alone)))
        return combined, visible_slots, (ess_min, ancestors, underflow)

    def _weigh(self, ll: np.ndarray) -> tuple[float | None, np.ndarray | None]:
        """One weighting of the particles by the ``(N,)`` log-likelihoods ``ll``, and a
        resampling if due. Returns ``(ESS/N, ancestors or None if not resampled)``;
        ``(None, None)`` when no particle kept any weight (the weights reset uniform)."""
        cfg, st = self.config, self._state
        n = st.n
        log_w = st.log_weights + ll
        w, lost = normalise_log_weights(log_w)
        if lost:
            st.log_weights = np.zeros(n)
            return None, None
        ess = effective_sample_size(w) / n
        if cfg.resample_always or ess < cfg.ess_threshold_ratio:
            idx = self._resampler(w, self._rng)
            st.log_weights = np.zeros(n)
            return ess, idx
        # Kept in log space: the log of w would floor at log(1e-300) whatever smaller
        # weights had been, and lose their ratios.
        st.log_weights = shift_log_weights(log_w)
        return ess, None

    def _initialise(self, detections: Detections, new: np.ndarray, known: np.ndarray | None) -> np.ndarray:
        """Create a landmark (or near/far pair) for each detection index in ``new``
        (noting its true id ``known[new]`` under known association)."""
        st, cfg = self._state, self.config
        if new.size == 0:
            return np.zeros(0, dtype=np.int64)
        n_kind = len(self._guesses)
        slots = st.allocate(new.size * n_kind).reshape(new.size, n_kind)
        ids = self._next_id + np.arange(new.size * n_kind, dtype=np.int64).reshape(new.size, n_kind)
        self._next_id += new.size * n_kind
        r_max = self.camera.max_range_m
        bearing = np.asarray(detections.bearing_rad, dtype=np.float64)[new]
        sigma = np.asarray(detections.sigma_rad, dtype=np.float64)[new] * cfg.sigma_inflation
        for kind, guess in enumerate(self._guesses):
            s = slots[:, kind]
            st.activate(s, ids[:, kind])
            xy = landmark_particles(st.pose, bearing, sigma, guess, cfg.min_range_frac * r_max, r_max, self._rng)
            st.lm[s] = (xy[..., 0] + 1j * xy[..., 1]).T
            st.partner[s] = ids[:, 1 - kind] if n_kind == 2 else -1
            st.capital[s] = cfg.initial_capital
            st.confirmed[s] = False
            st.quality[s] = 1.0
            st.created_step[s] = self._step
            st.true_id[s] = -1 if known is None else known[new]
            if st.templates is not None:
                st.templates[s] = detections.templates[new]
        return ids.ravel()

    def _manage_map(self, visible_slots: np.ndarray, hit_slots: np.ndarray, hit_q: np.ndarray) -> np.ndarray:
        """Update capital of the predicted-visible landmarks; delete and confirm (§7).

        ``hit_slots`` were associated this update with image quality ``hit_q``.
        """
        cfg, st = self.config, self._state
        st.quality[hit_slots] = hit_q
        if cfg.map_management == "none" or visible_slots.size == 0:
            return np.zeros(0, dtype=np.int64)
        hit_mask = np.zeros(st.capacity, dtype=bool)
        hit_mask[hit_slots] = True
        hit = hit_mask[visible_slots]
        st.capital[visible_slots] = update_capital(st.capital[visible_slots], True, hit, cfg.goal_capital)
        p = cfg.detection_probability * st.quality[visible_slots]
        doomed_mask = deletions(cfg.map_management, st.capital[visible_slots], cfg.goal_capital, p, cfg.ruin_threshold)
        if not cfg.ruin_on_hit:
            doomed_mask &= ~hit  # a hit leaves capital >= 1: only the ruin test could delete it
        if cfg.keep_confirmed:
            doomed_mask &= ~st.confirmed[visible_slots]
        doomed = visible_slots[doomed_mask]
        if cfg.map_management == "gamblers_ruin":
            cap = st.capital[visible_slots]
            partner_cap = np.full(cap.shape, -1, dtype=np.int64)
            paired = st.partner[visible_slots] >= 0
            partner_cap[paired] = st.capital[st.slots_of(st.partner[visible_slots][paired])]
            # A pair member confirms only when ahead of its partner: undecided rounds raise
            # both to the goal together, and a tie must not be broken by slot order.
            reached = visible_slots[(cap >= cfg.goal_capital) & (partner_cap < cap) & ~st.confirmed[visible_slots]]
            st.confirmed[reached] = True
            partners = st.partner[reached]
            doomed = np.concatenate([doomed, st.slots_of(partners[partners >= 0])])
        if doomed.size == 0:
            return np.zeros(0, dtype=np.int64)
        doomed = np.unique(doomed)
        gone = st.ids[doomed].copy()
        st.deactivate(doomed)
        st.partner[np.isin(st.partner, gone)] = -1
        st.partner[doomed] = -1
        return gone

    def _record(self, ess: float, ancestors: np.ndarray | None, underflow: bool) -> None:
        st = self._state
        # Right after resampling the weights are uniform: no log-sum-exp needed.
        w = np.full(st.n, 1.0 / st.n) if not st.log_weights.any() else normalise_log_weights(st.log_weights)[0]
        record = StepRecord(
            ess_ratio=ess,
            unique_ancestor_ratio=unique_ancestor_ratio(ancestors, st.n),
            landmark_diversity=self.landmark_diversity(),
            pose=st.pose,
            weights=w,
            resampled=ancestors is not None,
            weight_underflow=underflow,
        )
        for c in self._collectors:
            c.collect(record)

    # ---------------------------------------------------------------- estimates
    def _pose_mean(self, w: np.ndarray) -> np.ndarray:
        pose = self._state.pose
        return np.array([w @ pose[:, 0], w @ pose[:, 1], float(assoc.circular_mean(pose[:, 2], weights=w))])

    def estimate(self) -> MapEstimate:
        """Weighted means and covariances in the filter frame; landmarks in id order."""
        st = self._state
        w, _ = normalise_log_weights(st.log_weights)
        mean = self._pose_mean(w)
        resid = st.pose - mean
        resid[:, 2] = wrap_angle(resid[:, 2])
        slots = st.active_slots()
        lm = st.lm[slots]
        lm_mean = lm @ w
        d = lm - lm_mean[:, None]
        dx, dy = d.real, d.imag
        covs = np.empty((slots.size, 2, 2))
        covs[:, 0, 0] = (dx * dx) @ w
        covs[:, 1, 1] = (dy * dy) @ w
        covs[:, 0, 1] = covs[:, 1, 0] = (dx * dy) @ w
        return MapEstimate(
            pose_mean=mean,
            pose_cov=(resid * w[:, None]).T @ resid,
            landmark_ids=st.ids[slots].copy(),
            landmark_means=np.stack([lm_mean.real, lm_mean.imag], axis=1),
            landmark_covs=covs,
        )

    def snapshot(self) -> ParticleSnapshot:
        """Copies of the particle cloud (active landmarks in id order) and its weights."""
        st = self._state
        w, _ = normalise_log_weights(st.log_weights)
        slots = st.active_slots()
        return ParticleSnapshot(
            pose=st.pose.copy(),
            landmarks=np.ascontiguousarray(st.landmarks[:, slots]),
            landmark_ids=st.ids[slots].copy(),
            weights=w,
        )

    def diagnostics(self) -> Mapping[str, np.ndarray]:
        """Per-update diagnostics, each ``(T,)`` (see ``SlamFilter.diagnostics``)."""
        return summary(self._collectors)

    def landmark_diversity(self) -> np.ndarray:
        """``(L,)`` distinct particle values / N of each active landmark, in id order.

        Counted at the end of the last update (a landmark created then counts N); all NaN
        with ``track_diversity=False``.
        """
        st = self._state
        slots = st.active_slots()
        if not self.config.track_diversity:
            return np.full(slots.size, np.nan)
        return st.distinct[slots] / st.n

    @property
    def pair_ranges_m(self) -> tuple[float, float] | None:
        """``(near, far)`` centre pseudo-ranges of a new near/far pair, metres (§6); None
        with single-guess initialisation."""
        if len(self._guesses) != 2:
            return None
        near, far = self._guesses
        return near.centre_m, far.centre_m

    def landmark_book(self) -> LandmarkBook:
        """Pair partners, capital, confirmation, last ``Q``, creation step of active landmarks."""
        return self._state.book()
