"""``FilterConfig``: every switch and parameter of the particle filter, one frozen dataclass.

Each modification of Kwok & Rad (2006) is a field, so any ablation is a config. Section
numbers (§) refer to the paper; "project choice" marks rules the paper's surviving text
does not give (it stops in §5.2; README, The filters), implemented as documented here.

Two presets:

* ``FilterConfig.standard()`` — the paper's baseline PF (§3.1): nearest neighbour on the
  mean with hysteresis, sequential update (resample after every measurement), no
  crossover, no ``w^Q``, no appearance gate, a single pseudo-range guess per new
  landmark, no map management.
* ``FilterConfig.modified()`` — all of §4–7: BLX-α crossover (α = 0.5, p_c = 0.1) after
  resampling, batch update, ``w^Q``, diversified nearest neighbour over a sub-sample
  with hysteresis, appearance gate on the Wang–Bovik index, near/far pair
  initialisation, Gambler's-Ruin map management with pair resolution.

Both take keyword overrides; ``with_overrides`` parses strings (``"false"``, ``"0.3"``,
``"systematic"``) so a command line can set any field.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import typing
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from envs.camera import is_real_number
from filter.references import is_reference
from filter.resampling import RESAMPLERS, load_resampler

#: Allowed values of the string-valued fields (``resampling``: ``check_resampling``).
CHOICES: dict[str, tuple[str, ...]] = {
    "association": ("nearest", "diversified", "known"),
    "known_gates": ("none", "accept", "hysteresis"),
    "initialisation": ("single", "pair"),
    "map_management": ("none", "hit_count", "gamblers_ruin"),
    "new_landmark_test": ("candidates", "all"),
}

#: The range of an ``int`` field: the filters keep capitals, ids and counts in int64 arrays.
_INT64_MIN, _INT64_MAX = int(np.iinfo(np.int64).min), int(np.iinfo(np.int64).max)

#: Largest factor on a detection's sigma (``sigma_inflation``, and FastSLAM 2.0's
#: ``bearing_sigma_scale``): with ``Detections``' largest sigma the variance stays far
#: from overflow (a factor of 1e300 made it inf, and the landmark means NaN).
MAX_SIGMA_SCALE = 1000.0

#: Largest odometry-noise std of every filter config and the smoother's (``speed_noise_*``,
#: ``turn_noise_*``; FastSLAM 2.0's pose jitter too): far beyond any robot, as
#: ``filter.motion.MAX_ODOMETRY``; a larger one overflows its square (1e200 gave the
#: particle filter inf and NaN covariances, FastSLAM 2.0 an ``OverflowError``).
MAX_NOISE_STD = 1e6

#: Largest BLX-α ``crossover_alpha``: beyond 1 the children's spread outgrows the
#: parents' at every crossover, and a landmark nobody sees runs off (over 400 updates
#: of a synthetic world, α = 2 put a landmark particle 16 km away, α = 20 1e26 m).
MAX_CROSSOVER_ALPHA = 1.0

_TRUE = {"true", "1", "yes", "on"}
_FALSE = {"false", "0", "no", "off"}


@dataclass(frozen=True)
class FilterConfig:
    """Configuration of ``filter.particle_filter.ParticleFilter`` (frozen; see module doc).

    Particles and resampling (§3.1):
        n_particles: number of joint-state particles ``N`` (>= 10).
        resampling: scheme name in ``filter.resampling.RESAMPLERS`` (``systematic``,
            ``multinomial``, ``stratified``, ``residual``), or ``module:function``, a
            resampler of your own (``filter.resampling.load_resampler``).
        resample_always: resample after every weighting that used a measurement (the
            paper's PF); if False, only when ``ESS / N < ess_threshold_ratio``. A step with
            no usable measurement never resamples (its weights are unchanged).
        ess_threshold_ratio: ESS/N threshold in (0, 1] for ``resample_always=False``.

    Process model (eq. 2; noise on the controls, per particle):
        speed_noise_frac, speed_noise_mps: std of the speed used by each particle is
            ``speed_noise_frac * |v| + speed_noise_mps`` (m/s). Defaults 0.10 and 0.02.
        turn_noise_frac, turn_noise_radps: std of the turn rate is
            ``turn_noise_frac * |omega| + turn_noise_radps`` (rad/s). Defaults 0.10, 0.02.
            All four lie in [0, ``MAX_NOISE_STD``].
        The runner should set these from the scenario's odometry noise (a little larger
        keeps the filter consistent).

    Measurement (eqs. 3, 6):
        sigma_inflation: factor in (0, ``MAX_SIGMA_SCALE``] on each detection's ``sigma_rad`` in the
            likelihood, in the association test and in the ray-direction noise of the
            particles of a new landmark (§6; 1 = as reported). Measured on the
            front-end's measurements: 2 stops the modified PF's error from growing with
            N and is 0.11 m better in position at N = 400 (scenarios/RESULTS.md, "Particle count").

    §4.1 BLX-α crossover (landmark particles only, once per update, after resampling; an
    update that did not resample does not cross over). Each landmark draws its own
    random pairs (``filter.crossover``):
        crossover: on/off.
        crossover_alpha: α in [0, ``MAX_CROSSOVER_ALPHA`` = 1] (paper 0.5); children lie
            on the parents' segment extended by ``α d`` at both ends.
        crossover_prob: p_c in [0, 1) (paper 0.1), the expected fraction of particles
            moved per landmark. Being a fraction, the pairs drawn grow with N (3 at
            N = 50, 21 at N = 400); holding their number removes most of the modified
            PF's growth of position error with N (scenarios/RESULTS.md, "Particle count").

    §4.2 batch update:
        batch_update: True sums the log-likelihoods of all of a frame's associated
            measurements and resamples once; False resamples after each (sequential).
            Either way the frame is associated once, on the particles before any
            resampling: the sequential update does not re-associate its later
            measurements after the earlier ones' resamplings (project choice; the two
            modes then differ in the resampling alone), unless
            ``sequential_reassociation``.
        sequential_reassociation: with ``batch_update=False``, True associates each of
            the frame's detections, in the frame's order, against the particle set as
            resampled (and weighted) by the detections before it: the textbook sequential
            update. Each detection is associated alone by the same rules (association
            mode, gates, appearance gate, pair-member pick, rescue rule, a fresh
            sub-sample of the current particles), the landmarks the earlier detections of
            the frame took, with their pair partners, excluded (they still count in the
            new-landmark test); under ``association="known"`` with ``known_gates`` none or
            accept, every landmark of a taken true id is excluded, as ``assign_known``
            excludes them within a frame. Map management's predicted-visible set is the first
            detection's association's (the particles before any resampling) with the
            landmarks later detections took (each predicted visible in its own
            association, so every associated landmark wins its unit); new landmarks are
            initialised after all weighting, as with False. False
            (default): the frame is associated once (above). Requires
            ``batch_update=False`` (a batch update has no earlier measurements to
            re-associate after). Measured: scenarios/RESULTS.md, Ablation, claim 3.

    §4.3 measurement quality:
        quality_exponent: ``w <- w^Q`` (``log w <- Q log w``) with ``Q`` the pairing's
            image quality (Wang–Bovik UIQI of stored vs detected template).

    §5 data association (hysteresis nearest neighbour, ``eta = nu^2 / sigma^2``, sigma^2 =
    measurement variance + variance of the predicted bearing over the sub-sample):
        association: ``nearest`` (§5.1, predicted bearing of the mean pose and mean
            landmark) or ``diversified`` (§5.2, best ``eta`` over a particle sub-sample).
            Measured: the modified PF's position error grows with N; with ``nearest``
            that growth is not significant (scenarios/RESULTS.md, "Particle count"). ``known`` is a
            research baseline, not the paper's: the measurement source's true landmark
            ids decide (``ParticleFilter.update``'s ``true_ids``), so association errors
            can be told from estimation errors. Under ``nearest`` and ``diversified`` a
            frame is assigned greedily one to one by ascending ``eta``
            (``association.assign``; project addition, §5.1 tests each measurement on its
            own): a landmark, with its near/far pair partner, takes at most one detection
            per frame; another detection inside γ1 of it goes to the next free landmark
            inside γ1, or, with none, is ambiguous and unused (in the frame's order,
            not by ``eta``, with ``sequential_reassociation``).
        diversified_rescue: under ``diversified``, an association that only the
            diversified test accepts — its ``eta`` at the mean state (§5.1's test, same
            sigma^2) is ``>= gate_accept`` — is made and weighted (True, §5.2). False
            (a project option, not the paper's): it is left ambiguous and unused, so
            the diversified test decides only which detections start landmarks and the
            order of the greedy assignment. Measured: those rescued associations are
            what makes the modified PF's position worse than the standard PF's, the
            correct ones more than the wrong (scenarios/RESULTS.md, "Ablation", claim 5).
        known_gates: what the gates still do under ``known`` association. ``none``: a
            detection goes to its true landmark's landmark whenever one is predicted
            visible; ``accept``: only when its ``eta < gate_accept`` (else unused);
            ``hysteresis``: the filter's own rule (``association.assign``, no appearance
            gate) against the landmarks of its true id only, so a detection far from all
            of them starts a new landmark for that id.
        gate_accept: γ1 (paper 3.8, 95 % for 1 dof): ``eta < γ1`` associates.
        gate_new: γ2 (paper 10.8, 99.9 %): ``eta > γ2`` for every candidate landmark
            starts a new one; in between the detection is ambiguous and unused. The
            candidates are the landmarks at least one sub-sample particle sees (in the
            field of view, within the camera's range), not every landmark as §5.1 has
            it: a landmark no sub-sample particle sees does not stop a detection on its
            bearing from starting a new one (project choice; ``new_landmark_test``).
        new_landmark_test: which landmarks the ``eta > gate_new`` test of a new landmark
            runs over. ``candidates`` (default, the project choice above): the
            candidate landmarks only. ``all`` (§5.1 as written): every active landmark,
            seen by the sub-sample or not, with the same ``eta`` and sigma^2 as the
            association mode uses (``nearest``: the mean state's predicted bearing;
            ``diversified``: the best over the sub-sample); a detection within
            ``gate_new`` of a non-candidate landmark is ambiguous and unused instead of
            new. Only candidates can be associated, either way. Under ``known``
            association the true ids decide which detections start landmarks, so
            ``all`` is refused there. Measured: README, The filters.
        subsample_fraction, subsample_min: the sub-sample has
            ``max(subsample_min, round(subsample_fraction * N))`` particles (capped at N),
            drawn without replacement once per update (one particle from each of that
            many equal strata of the particle index, ``association.stratified_subsample``)
            and shared by all landmarks (project choice: 10 %, at least 10). It also
            gives the visibility fraction and the predicted-bearing spread in both
            association modes.
        visible_fraction: a landmark is predicted visible when at least this fraction of
            the sub-sample sees it in the field of view and within the camera's range
            (project choice, 0.5). Only predicted-visible landmarks can be associated,
            are weighted, and win or lose capital.
        pair_decision_margin: between the two members of a near/far pair that both pass
            the gates, the one with the larger marginal likelihood of the bearing over the
            particles is associated; the other loses capital only if the log evidence
            ratio exceeds this margin (>= 0; project choice 3.0, "strong" evidence), else
            it counts as seen. A pair member reaching the goal is confirmed only when its
            partner's capital is lower.
        appearance_gate: reject a bearing-accepted pairing whose ``Q`` is below
            ``appearance_threshold`` (§5 intro; project choice: Wang–Bovik UIQI).
        appearance_threshold: in [0, 1].
        template_refresh: False (default): a landmark keeps the template of the frame
            that created it, so ``Q`` measures the change since then and falls with the
            landmark's age. True: each associated detection's template replaces it, so
            ``Q`` compares consecutive sightings (nearer the paper's "similarity between
            consecutive frames"). Project choice; measured in scenarios/RESULTS.md
            ("Particle count").
        template_width_px: template width ``T`` expected from the front-end (its
            ``FrontEndConfig.template_width_px``, default 9); used when ``Q`` is needed.

    §6 landmark initialisation (range along the measured bearing, uniform in
    ``[centre - spread, centre + spread]``, as fractions of ``camera.max_range_m``; project
    choice), the bearing itself drawn with the detection's sigma:
        initialisation: ``single`` (one pseudo range) or ``pair`` (near and far copies,
            linked as pair partners).
        single_range_frac, single_spread_frac: defaults 0.4 ± 0.2.
        near_range_frac, near_spread_frac: defaults 0.2 ± 0.15.
        far_range_frac, far_spread_frac: defaults 0.6 ± 0.3.
        min_range_frac: no landmark particle nearer than this fraction (0.03).

    §7 map management (project choice; README, The filters): a landmark predicted visible
    wins one unit of capital when associated and loses one otherwise, capped at the goal:
        map_management: ``none``; ``hit_count`` (delete at capital 0); or
            ``gamblers_ruin`` (delete at capital 0 or when the ruin probability exceeds
            ``ruin_threshold``; at the goal the landmark is confirmed and its pair partner
            deleted).
        initial_capital: capital of a new landmark (>= 1).
        goal_capital: ``K`` (> initial_capital).
        detection_probability: base win probability ``p``, scaled by the landmark's last
            pairing ``Q`` in the ruin probability.
        ruin_threshold: in (0, 1].
        keep_confirmed: a confirmed landmark is never deleted (project choice, default
            False: it loses capital and can be deleted like any other), so the map keeps
            what it has confirmed for when the robot comes back. Only
            ``gamblers_ruin`` confirms landmarks.
        ruin_on_hit: the ruin test also judges the landmarks associated in this update
            (default True, the rule as stated: a hit of middling ``Q`` lowers ``p`` below
            what its capital needs, and the landmark is deleted in the update that
            associated it). False: a landmark associated in this update (or its pair
            partner counted as seen) is not deleted by its ruin probability; misses still
            are (project option, README The filters).

    Storage and diagnostics:
        initial_capacity: landmark slots allocated at start (doubled when full).
        track_diversity: track exactly which particles share a landmark value, for the
            ``landmark_diversity`` diagnostic (O(N C) index work per update over the
            active slots, ~0.9 ms of a ~3.2 ms step at N = 1000, C = 200 on a loaded
            2-core machine, ``benchmarks/filter_speed.py``); False skips it and reports
            NaN. Changes nothing else.
    """

    n_particles: int = 1000
    resampling: str = "systematic"
    resample_always: bool = True
    ess_threshold_ratio: float = 0.5

    speed_noise_frac: float = 0.10
    speed_noise_mps: float = 0.02
    turn_noise_frac: float = 0.10
    turn_noise_radps: float = 0.02

    sigma_inflation: float = 1.0

    crossover: bool = True
    crossover_alpha: float = 0.5
    crossover_prob: float = 0.1

    batch_update: bool = True
    sequential_reassociation: bool = False
    quality_exponent: bool = True

    association: str = "diversified"
    diversified_rescue: bool = True
    known_gates: str = "none"
    new_landmark_test: str = "candidates"
    gate_accept: float = 3.8
    gate_new: float = 10.8
    subsample_fraction: float = 0.1
    subsample_min: int = 10
    visible_fraction: float = 0.5
    pair_decision_margin: float = 3.0
    appearance_gate: bool = True
    appearance_threshold: float = 0.3
    template_refresh: bool = False
    template_width_px: int = 9

    initialisation: str = "pair"
    single_range_frac: float = 0.4
    single_spread_frac: float = 0.2
    near_range_frac: float = 0.2
    near_spread_frac: float = 0.15
    far_range_frac: float = 0.6
    far_spread_frac: float = 0.3
    min_range_frac: float = 0.03

    map_management: str = "gamblers_ruin"
    initial_capital: int = 3
    goal_capital: int = 10
    detection_probability: float = 0.9
    ruin_threshold: float = 0.9
    keep_confirmed: bool = False
    ruin_on_hit: bool = True

    initial_capacity: int = 16
    track_diversity: bool = True

    def __post_init__(self) -> None:
        check_field_types(self, finite_floats=True)
        for name, allowed in CHOICES.items():
            if getattr(self, name) not in allowed:
                raise ValueError(
                    f"FilterConfig.{name} must be one of {allowed}, got {getattr(self, name)!r}"
                )
        check_resampling(self)
        self._check("n_particles", self.n_particles >= 10, ">= 10")
        # A silent no-op otherwise, and recorded as an override that changes nothing.
        self._check("known_gates", self.known_gates == "none" or self.association == "known",
                    "'none' unless association is 'known' (it says what the gates do under known association)")
        self._check("new_landmark_test", self.new_landmark_test == "candidates" or self.association != "known",
                    "'candidates' when association is 'known' (the true ids decide which detections start "
                    "landmarks there)")
        self._check("sequential_reassociation", not (self.sequential_reassociation and self.batch_update),
                    "false when batch_update is true (it re-associates the sequential update's later "
                    "measurements; set batch_update=false)")
        self._check("ess_threshold_ratio", 0.0 < self.ess_threshold_ratio <= 1.0, "in (0, 1]")
        for name in ("speed_noise_frac", "speed_noise_mps", "turn_noise_frac", "turn_noise_radps"):
            self._check(name, 0.0 <= getattr(self, name) <= MAX_NOISE_STD, f"in [0, {MAX_NOISE_STD:g}]")
        self._check("sigma_inflation", 0.0 < self.sigma_inflation <= MAX_SIGMA_SCALE, f"in (0, {MAX_SIGMA_SCALE:g}]")
        self._check("crossover_alpha", 0.0 <= self.crossover_alpha <= MAX_CROSSOVER_ALPHA, f"in [0, {MAX_CROSSOVER_ALPHA:g}]")
        self._check("crossover_prob", 0.0 <= self.crossover_prob < 1.0, "in [0, 1)")
        self._check("gate_accept", self.gate_accept > 0.0, "> 0")
        self._check("gate_new", self.gate_new >= self.gate_accept, f">= gate_accept ({self.gate_accept!r})")
        self._check("subsample_fraction", 0.0 < self.subsample_fraction <= 1.0, "in (0, 1]")
        self._check("subsample_min", self.subsample_min >= 1, ">= 1")
        self._check("visible_fraction", 0.0 < self.visible_fraction <= 1.0, "in (0, 1]")
        self._check("pair_decision_margin", self.pair_decision_margin >= 0.0, ">= 0")
        self._check("appearance_threshold", 0.0 <= self.appearance_threshold <= 1.0, "in [0, 1]")
        self._check("template_width_px", self.template_width_px >= 1, ">= 1")
        for name in ("single_range_frac", "near_range_frac", "far_range_frac", "min_range_frac"):
            self._check(name, getattr(self, name) > 0.0, "> 0")
        for name in ("single_spread_frac", "near_spread_frac", "far_spread_frac"):
            self._check(name, getattr(self, name) >= 0.0, ">= 0")
        self._check("min_range_frac", self.min_range_frac < 1.0, "< 1 (a fraction of the camera's range)")
        for kind in ("single", "near", "far"):
            centre, spread = getattr(self, f"{kind}_range_frac"), getattr(self, f"{kind}_spread_frac")
            # A band outside [min_range_frac, 1] would put every particle on its clip bound.
            self._check(
                f"{kind}_range_frac",
                centre - spread <= 1.0 and centre + spread >= self.min_range_frac,
                f"such that [{kind}_range_frac - {kind}_spread_frac, {kind}_range_frac + "
                f"{kind}_spread_frac] overlaps [min_range_frac, 1]",
            )
        # Else the pair's "near" member is the far guess: the pair-resolution scores and the
        # near/far labels of the logs would read the wrong way round.
        self._check("near_range_frac", self.near_range_frac < self.far_range_frac,
                    f"< far_range_frac ({self.far_range_frac!r}): the near guess nearer than the far one")
        self._check("initial_capital", self.initial_capital >= 1, ">= 1")
        self._check("goal_capital", self.goal_capital > self.initial_capital, f"> initial_capital ({self.initial_capital!r})")
        self._check("detection_probability", 0.0 < self.detection_probability <= 1.0, "in (0, 1]")
        self._check("ruin_threshold", 0.0 < self.ruin_threshold <= 1.0, "in (0, 1]")
        self._check("initial_capacity", self.initial_capacity >= 1, ">= 1")

    def _check(self, name: str, ok: bool, rule: str) -> None:
        require(self, name, ok, rule)

    @property
    def subsample_size(self) -> int:
        """Particles in the association sub-sample (§5.2), at most ``n_particles``."""
        wanted = max(self.subsample_min, int(round(self.subsample_fraction * self.n_particles)))
        return min(wanted, self.n_particles)

    @classmethod
    def standard(cls, **overrides: Any) -> "FilterConfig":
        """The paper's baseline PF (§3.1); keyword arguments override fields."""
        base = dict(
            crossover=False,
            batch_update=False,
            quality_exponent=False,
            association="nearest",
            appearance_gate=False,
            initialisation="single",
            map_management="none",
        )
        base.update(overrides)
        return cls(**base)

    @classmethod
    def modified(cls, **overrides: Any) -> "FilterConfig":
        """The Kwok-Rad modified PF, all of §4-7; keyword arguments override fields."""
        base = dict(
            crossover=True,
            crossover_alpha=0.5,
            crossover_prob=0.1,
            batch_update=True,
            quality_exponent=True,
            association="diversified",
            appearance_gate=True,
            initialisation="pair",
            map_management="gamblers_ruin",
        )
        base.update(overrides)
        return cls(**base)

    def with_overrides(self, overrides: Mapping[str, Any]) -> "FilterConfig":
        """A copy with fields replaced; string values are parsed to the field's type.

        Raises:
            ValueError: an unknown field name, an unparsable string, or a value the
                field's validation rejects (the message names the field).
        """
        return replace_with_overrides(self, overrides)


def check_field_types(config: Any, finite_floats: bool) -> None:
    """Every field of the dataclass ``config`` has its annotated type: a ``bool`` field a
    bool, an ``int`` field an int within int64 (numpy's too; not a bool: ``True`` is no
    particle count; the filters store counts and capitals as int64 arrays), a ``float`` field an int or float that is not NaN (nor inf with
    ``finite_floats``; nor an int beyond float64's range), a ``str`` field a str. ``ValueError("Class.name must be <type>, got <value>")`` otherwise."""
    cls = type(config)
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        kind = hints[f.name]
        ok = (
            isinstance(value, (bool, np.bool_))
            if kind is bool
            else isinstance(value, (int, np.integer)) and not isinstance(value, bool)
            if kind is int
            else is_real_number(value)
            if kind is float
            else isinstance(value, str)
        )
        if not ok:
            raise ValueError(f"{cls.__name__}.{f.name} must be {kind.__name__}, got {value!r}")
        if kind is int and not _INT64_MIN <= value <= _INT64_MAX:
            raise ValueError(f"{cls.__name__}.{f.name} must be an int within int64, got {value!r}")
        if kind is float and (math.isnan(value) or finite_floats and math.isinf(value)):
            raise ValueError(f"{cls.__name__}.{f.name} must be {'finite' if finite_floats else 'a number, not NaN'}, got {value!r}")


def require(config: Any, name: str, ok: bool, rule: str) -> None:
    """The check every config class runs on its fields: unless ``ok``, raise
    ``ValueError("Class.name must be <rule>, got <value>")``."""
    if not ok:
        raise ValueError(f"{type(config).__name__}.{name} must be {rule}, got {getattr(config, name)!r}")


def check_resampling(config: Any) -> None:
    """The check of ``config.resampling`` every config class runs: a scheme of
    ``filter.resampling.RESAMPLERS``, or a ``module:function`` resampler of your own that
    imports (``load_resampler``); ``ValueError`` naming the config class otherwise."""
    name = config.resampling
    if is_reference(name):
        try:
            load_resampler(name)
        except ValueError as exc:
            raise ValueError(f"{type(config).__name__}.resampling: {exc}") from None
        return
    require(config, "resampling", name in RESAMPLERS,
            f"one of {tuple(sorted(RESAMPLERS))}, or module:function (a resampler of your own)")


def did_you_mean(name: object, choices: Any) -> str:
    """`` (did you mean 'X'?)`` for the choice ``name`` most likely misspells (the same
    name in another case first, then ``difflib``'s closest), or ``""`` when none is close.
    Only strings are compared: a ``name`` that is no string (an override keyed by ``1``
    or ``None``) gets ``""``, and choices that are no strings are passed over."""
    if not isinstance(name, str):
        return ""
    choices = sorted(c for c in choices if isinstance(c, str))
    same = [c for c in choices if c.lower() == name.lower()]
    close = same or difflib.get_close_matches(name, choices, n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


def replace_with_overrides(config: Any, overrides: Mapping[str, Any]) -> Any:
    """A copy of the frozen dataclass ``config`` with ``overrides`` applied.

    String values (command-line ``--set FIELD=VALUE`` input) are parsed to the field's
    annotated type (``bool``, ``int``, ``float`` or ``str``); other values are used as
    they are. The copy goes through the dataclass's own validation.

    Raises:
        TypeError: ``overrides`` is not a mapping.
        ValueError: an unknown field name or an unparsable string (the message names the
            config class and the field).
    """
    cls = type(config)
    if not isinstance(overrides, Mapping):
        raise TypeError(f"{cls.__name__} overrides must be a mapping of field names to values, got {type(overrides).__name__}")
    hints = typing.get_type_hints(cls)
    known = {f.name for f in dataclasses.fields(config)}
    parsed: dict[str, Any] = {}
    for name, raw in overrides.items():
        if name not in known:
            raise ValueError(f"unknown {cls.__name__} field {name!r}{did_you_mean(name, known)}; "
                             f"known fields: {', '.join(sorted(known))}")
        parsed[name] = _parse(f"{cls.__name__}.{name}", hints[name], raw) if isinstance(raw, str) else raw
    return dataclasses.replace(config, **parsed)


def canonically_spelled(cls: type, pairs: Any) -> tuple[tuple[str, str], ...]:
    """``(field, text)`` ``pairs`` of the dataclass ``cls`` with each text spelled as
    ``canonical_spelling`` spells its field's type; a field ``cls`` lacks is left as given
    (the config then refuses it, naming the field)."""
    hints = typing.get_type_hints(cls)
    return tuple((name, canonical_spelling(hints[name], text) if name in hints else text) for name, text in pairs)


def canonical_spelling(kind: type, text: str) -> str:
    """``text`` as the one spelling of its value of type ``kind`` (``bool``, ``int``,
    ``float`` or ``str``), so that equal values make equal resume keys: a float as its
    shortest repr, a whole one without ``.0`` (``0.10``, ``1e-1`` -> ``0.1``; ``2.0`` ->
    ``2``), an int in decimal (``+05`` -> ``5``), a bool ``true``/``false`` (``yes``,
    ``1``, ``True`` -> ``true``). It parses to exactly what ``text`` did; a text that does
    not parse is returned unchanged (the config then refuses it, naming the field).
    """
    try:
        value = _parse("", kind, text)
    except ValueError:
        return text
    if kind is bool:
        return "true" if value else "false"
    if kind is float:
        shortest = repr(value + 0.0)  # -0.0 + 0.0 is 0.0: one spelling of zero
        return shortest[:-2] if shortest.endswith(".0") else shortest
    return str(value)


def _parse(field: str, kind: type, text: str) -> Any:
    """Parse ``text`` as a value of ``kind`` for ``field`` (``"Class.name"``, for errors)."""
    s = text.strip()
    if kind is str:
        return s
    if kind is bool:
        low = s.lower()
        if low in _TRUE:
            return True
        if low in _FALSE:
            return False
        raise ValueError(f"{field}: cannot read {text!r} as a boolean (true/false)")
    try:
        if kind is int:
            return int(s)
        return float(s)
    except ValueError:
        raise ValueError(f"{field}: cannot read {text!r} as {kind.__name__}") from None
