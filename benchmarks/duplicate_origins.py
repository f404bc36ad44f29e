"""Where the particle filters' *second copies* of landmarks come from, measured inside
the filter.

A second copy is born when the filter decides ``NEW_LANDMARK`` on a detection whose
true landmark already has a live filter landmark (``association_accuracy`` counts the
decision wrong). Each filter landmark takes the true id of the detection that created
it (as ``scenarios.scoring.traced_creations``). At each such birth, from inside the
filter's association (the same sub-sample, ``eta`` and sigma^2 it used), the existing
copies of that true id are classified:

* ``a``: none was a candidate (no sub-sample particle saw it: out of the field of view or
  beyond ``max_range_m`` for every sub-sample particle);
* ``b``: candidates, none predicted visible (below ``visible_fraction``); the new-landmark
  test runs over every candidate, visible or not, so these too had ``eta > γ2``;
* ``c``: some copy predicted visible, every candidate copy with ``eta > γ2``;
* ``d``: anything else (a candidate copy with ``eta <= γ2``: the rule above says there
  is none; counted as a check).

For ``b`` and ``c`` the copy with the smallest ``eta`` is described: ``eta``, the
innovation ``|nu|`` (the one the association used: the mean state's for ``nearest``, the
nearest sub-sample particle's for ``diversified``) in degrees and in sigmas, sigma and
the detection's own sigma (degrees), the share of sigma^2 that is the predicted-bearing
spread over the sub-sample, and the copy's position error against its true landmark.
The mean-state innovation is split exactly into a pose part (measured bearing minus the
true landmark's bearing from the mean pose: pose error and measurement noise) and a
landmark part (the true landmark's bearing minus the copy's, both from the mean pose).
For ``a`` the copy nearest its true landmark is described: its position error and why
the sub-sample missed it (out of the field of view, beyond range).

Then the final map's duplicates (``scoring.map_scores``) by how they were born (second
copy by class, first copy of its true id, spurious detection), and whether map
management could have deleted them: predicted-visible updates, hits and misses after
birth; the modified PF's capital and confirmation at the end; for the standard PF
(``map_management="none"``: nothing is ever deleted) a *shadow* hit count (capital from
``initial_capital``, +1 a hit, -1 a miss while predicted visible, deleted at 0) on the
same history, a counterfactual that ignores how a deletion would change the rest.

Counting changes no draw: the episodes equal the plain ``run_episode`` ones to the last
digit. ``--json PATH`` also writes ``{"episodes": [...], "births": [...],
"duplicates": [...], "summary": {...}}``.

    .venv/bin/python benchmarks/duplicate_origins.py        # 36 episodes, ~75 s on 2 cores
"""

from __future__ import annotations

import copy
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

from envs.camera import wrap_angle
from filter import association as assoc
from filter.interface import NEW_LANDMARK, UpdateResult
from filter.measurements import Detections
from filter.particle_filter import ParticleFilter
from filter.resampling import normalise_log_weights
from scenarios.cli import parse_episode_grid, write_json
from scenarios.runner import EpisodeSpec, run_wrapped_episode, to_world_points, to_world_poses
from scenarios.scoring import LANDMARK_GATE_M, association_decisions, map_matching

FILTERS = ("standard", "modified")
CLASSES = ("a", "b", "c", "d")
CLASS_NAMES = {
    "a": "not candidates (no sub-sample particle sees a copy)",
    "b": "candidates, none predicted visible (eta > g2)",
    "c": "predicted visible, eta > g2",
    "d": "other (a candidate copy within g2)",
}


class DuplicateOriginFilter(ParticleFilter):
    """A particle filter that records, at each new-landmark decision on a detection of a
    true landmark it already has, why its existing copies did not stop it."""

    def __init__(self, pf: ParticleFilter, rng: np.random.Generator) -> None:
        super().__init__(pf.config, pf.camera, rng)
        if self.config.sequential_reassociation:
            raise ValueError("duplicate_origins does not follow sequential_reassociation")
        self.origin: dict[int, int] = {}  # filter landmark id -> true id of its creating detection
        self.births: list[dict[str, Any]] = []  # one per new-landmark decision on a true landmark
        self._truth = np.zeros(0, dtype=np.int64)
        self._frame_births: dict[int, dict[str, Any]] = {}  # detection index -> its birth, this update
        self._eta: np.ndarray | None = None
        self.eta_check = 0.0  # largest |recomputed - filter's| eta (relative), finite entries
        cap = 1024
        self.n_visible = np.zeros(cap, dtype=np.int64)
        self.n_hit = np.zeros(cap, dtype=np.int64)
        self.shadow = np.full(cap, self.config.initial_capital, dtype=np.int64)
        self.shadow_ruin_step = np.full(cap, -1, dtype=np.int64)
        self.deleted_total = 0

    def _grow(self, top: int) -> None:
        while top >= self.n_visible.size:
            extra = self.n_visible.size
            self.n_visible = np.concatenate([self.n_visible, np.zeros(extra, dtype=np.int64)])
            self.n_hit = np.concatenate([self.n_hit, np.zeros(extra, dtype=np.int64)])
            self.shadow = np.concatenate([self.shadow, np.full(extra, self.config.initial_capital, dtype=np.int64)])
            self.shadow_ruin_step = np.concatenate([self.shadow_ruin_step, np.full(extra, -1, dtype=np.int64)])

    def update(self, detections: Detections, true_ids: np.ndarray | None = None) -> UpdateResult:
        self._truth = np.full(len(detections), -1, dtype=np.int64) if true_ids is None else np.asarray(true_ids)
        self._frame_births = {}
        result = super().update(detections, true_ids)
        new = np.flatnonzero(result.associations == NEW_LANDMARK)
        per = result.created_ids.reshape(new.size, -1) if new.size else np.zeros((0, 1), dtype=np.int64)
        for k, ids in zip(new, per):
            self.origin.update((int(i), int(self._truth[k])) for i in ids)
            if int(k) in self._frame_births:
                self._frame_births[int(k)]["created_ids"] = [int(i) for i in ids]
        self.deleted_total += int(np.asarray(result.deleted_ids).size)
        return result

    def _assign(self, eta: np.ndarray, *args: Any, **kwargs: Any) -> assoc.FrameAssociation:
        self._eta = eta
        return super()._assign(eta, *args, **kwargs)

    def _associate(self, templates: np.ndarray, bearing: np.ndarray, variance: np.ndarray,
                   half_precision: np.ndarray, slots: np.ndarray, known: np.ndarray | None,
                   taken_slots: np.ndarray | None = None) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray]:
        replay = copy.deepcopy(self._rng)  # the sub-sample the filter is about to draw
        self._eta = None
        frame, cand, visible, quality = super()._associate(
            templates, bearing, variance, half_precision, slots, known, taken_slots
        )
        self._describe(frame, cand, visible, bearing, variance, slots, replay)
        return frame, cand, visible, quality

    def _describe(self, frame: assoc.FrameAssociation, cand: np.ndarray, visible: np.ndarray, bearing: np.ndarray,
                  variance: np.ndarray, slots: np.ndarray, replay: np.random.Generator) -> None:
        """Record each new-landmark decision of ``frame`` (first copy, spurious, or a second
        copy with its class); ``replay`` redraws the filter's sub-sample."""
        cfg, st = self.config, self._state
        new = np.flatnonzero(frame.code == NEW_LANDMARK)
        if new.size == 0:
            return
        live_truth = np.array([self.origin.get(int(i), -1) for i in st.ids[slots]], dtype=np.int64)
        sub = assoc.stratified_subsample(st.n, cfg.subsample_size, replay) if slots.size else None
        w, _ = normalise_log_weights(st.log_weights)
        pose_mean = self._pose_mean(w)
        for k in new.tolist():
            t = int(self._truth[k])
            if t < 0:
                self._frame_births[k] = {"step": self._step, "true_id": t, "kind": "spurious"}
                continue
            copies = slots[live_truth == t]
            if copies.size == 0:
                self._frame_births[k] = {"step": self._step, "true_id": t, "kind": "first"}
                continue
            sight = assoc.sight_lines(st.pose[sub], st.lm[copies][:, sub])
            seen = self.camera.sees(sight.bearing, sight.range2)
            col_of = np.full(st.capacity, -1, dtype=np.int64)
            col_of[cand] = np.arange(cand.size)
            col = col_of[copies]  # candidate column of each copy, -1 when none
            in_cand = col >= 0
            lm_mean = st.lm[copies] @ w
            mean_b, _ = assoc.predicted_bearings(pose_mean[None, :], np.stack([lm_mean.real, lm_mean.imag], axis=1))
            centre = np.arctan2(sight.mean_direction[1], sight.mean_direction[0])
            dev = assoc.circle_distance(sight.bearing, centre[:, None])
            spread2 = (dev * dev).sum(axis=1) / dev.shape[1]
            sigma2 = variance[k] + spread2
            nu_mean = np.abs(wrap_angle(bearing[k] - mean_b))
            nu_used = nu_mean if cfg.association == "nearest" else assoc.nearest_on_circle(
                np.array([bearing[k]]), sight.bearing)[:, 0]
            eta = nu_used * nu_used / sigma2
            if self._eta is not None and in_cand.any():
                theirs = self._eta[k, col[in_cand]]
                fin = np.isfinite(theirs)
                if fin.any():
                    rel = np.abs(eta[in_cand][fin] - theirs[fin]) / np.maximum(np.abs(theirs[fin]), 1e-300)
                    self.eta_check = max(self.eta_check, float(rel.max()))
            vis = np.zeros(copies.size, dtype=bool)
            vis[in_cand] = visible[col[in_cand]]
            if not in_cand.any():
                cls = "a"
            elif np.any(in_cand & (eta <= cfg.gate_new)):
                cls = "d"
            elif not vis.any():
                cls = "b"
            else:
                cls = "c"
            j = int(np.flatnonzero(in_cand)[np.argmin(eta[in_cand])]) if in_cand.any() else -1
            self._frame_births[k] = rec = {
                "step": self._step, "true_id": t, "kind": "second", "class": cls, "copies": int(copies.size),
                "copies_xy": np.stack([lm_mean.real, lm_mean.imag], axis=1).tolist(),
                "pose_mean": pose_mean.tolist(), "bearing_rad": float(bearing[k]),
                "meas_sigma_rad": float(np.sqrt(variance[k])), "chosen": j,
                "mean_bearing_rad": mean_b.tolist(),
                "copies_age_steps": (self._step - st.created_step[copies]).tolist(),
                "fraction_seen": (seen.mean(axis=1)).tolist(),
                "fraction_out_of_fov": (np.abs(sight.bearing) > 0.5 * self.camera.hfov_rad).mean(axis=1).tolist(),
                "fraction_beyond_range": (sight.range2 > self.camera.max_range_m ** 2).mean(axis=1).tolist(),
            }
            if j >= 0:
                rec.update(eta=float(eta[j]), nu_rad=float(nu_used[j]), nu_mean_rad=float(nu_mean[j]),
                           sigma_rad=float(np.sqrt(sigma2[j])), spread_share=float(spread2[j] / sigma2[j]),
                           visible=bool(vis[j]))
            self.births.append(rec)

    def _manage_map(self, visible_slots: np.ndarray, hit_slots: np.ndarray, hit_q: np.ndarray) -> np.ndarray:
        st = self._state
        if visible_slots.size:
            ids = st.ids[visible_slots]
            self._grow(int(ids.max()))
            hit = np.isin(visible_slots, hit_slots)
            self.n_visible[ids] += 1
            self.n_hit[ids[hit]] += 1
            cap = np.minimum(self.shadow[ids] + np.where(hit, 1, -1), self.config.goal_capital)
            self.shadow[ids] = cap
            ruined = ids[(cap <= 0) & (self.shadow_ruin_step[ids] < 0)]
            self.shadow_ruin_step[ruined] = self._step
        return super()._manage_map(visible_slots, hit_slots, hit_q)


def run_one(args: tuple[str, str, int, int, int | None]) -> dict[str, Any]:
    """One episode: ``(scenario, filter, seed index, particles, max_steps)``."""
    scenario, name, seed, particles, max_steps = args
    spec = EpisodeSpec(scenario=scenario, filter=name, seed_index=seed, particles=particles, max_steps=max_steps)
    record, log, pf = run_wrapped_episode(spec, DuplicateOriginFilter)
    start = log["start_pose"]
    truth = dict(zip(log["true_landmark_ids"].tolist(), log["true_landmark_positions"]))
    tag = {"scenario": scenario, "filter": name, "seed": seed}
    births = []
    for b in pf.births:
        t, row = b["true_id"], b["step"]
        xy = to_world_points(np.asarray(b["copies_xy"]).reshape(-1, 2), start)
        err = np.linalg.norm(xy - truth[t], axis=1)
        pose = to_world_poses(np.asarray(b["pose_mean"])[None, :], start)[0]
        true_pose = log["true_pose"][row]
        j = b["chosen"] if b["chosen"] >= 0 else int(np.argmin(err))
        # The mean-state innovation z - h(copy) split at the true landmark's bearing from the mean pose.
        true_b = float(wrap_angle(np.arctan2(truth[t][1] - pose[1], truth[t][0] - pose[0]) - pose[2]))
        out = {**tag, "step": row, "true_id": t, "class": b["class"], "copies": b["copies"],
               "copy_error_m": float(err[j]), "best_copy_error_m": float(err.min()),
               "pose_error_m": float(np.linalg.norm(pose[:2] - true_pose[:2])),
               "heading_error_rad": float(wrap_angle(pose[2] - true_pose[2])),
               "meas_sigma_rad": b["meas_sigma_rad"],
               "nu_pose_part_rad": float(wrap_angle(b["bearing_rad"] - true_b)),
               "nu_landmark_part_rad": float(wrap_angle(true_b - b["mean_bearing_rad"][j])),
               "fraction_seen": b["fraction_seen"][j], "fraction_out_of_fov": b["fraction_out_of_fov"][j],
               "fraction_beyond_range": b["fraction_beyond_range"][j],
               "copy_age_s": b["copies_age_steps"][j] * float(log["dt_s"])}
        for key in ("eta", "nu_rad", "nu_mean_rad", "sigma_rad", "spread_share", "visible"):
            out[key] = b.get(key)
        out["created_ids"] = b.get("created_ids", [])
        births.append(out)
    # Which birth made each landmark.
    made_by: dict[int, dict[str, Any]] = {}
    for b in pf.births:
        for lid in b.get("created_ids", []):
            made_by[lid] = b
    matching = map_matching(log)
    rows = np.flatnonzero(matching.unmatched & matching.near_any)  # the duplicates, as map_scores counts them
    gap = np.linalg.norm(matching.est[rows, None, :] - matching.true[None, :, :], axis=2)
    nearest_true = matching.true_ids[np.argmin(gap, axis=1)] if rows.size else np.zeros(0, dtype=np.int64)
    map_ids = log["map_ids"]
    book = pf.landmark_book()
    book_row = {int(i): r for r, i in enumerate(book.ids)}
    id_set = set(map_ids.tolist())
    matched = set(map_ids[matching.est_idx].tolist())
    duplicates = []
    created_step = dict(zip(log["created_id"].tolist(), log["created_step"].tolist()))
    # Copies of each true id in the final map, by the detection that created them.
    final_copies: dict[int, int] = {}
    for lid in map_ids.tolist():
        t = pf.origin.get(int(lid), -1)
        if t >= 0:
            final_copies[t] = final_copies.get(t, 0) + 1
    est = matching.est
    for r, near in zip(rows.tolist(), nearest_true.tolist()):
        lid = int(map_ids[r])
        t = pf.origin.get(lid, -1)
        birth = made_by.get(lid)
        kind = ("spurious" if t < 0 else f"second-{birth['class']}" if birth is not None else "first")
        partner = int(book.partner_ids[book_row[lid]])
        pf._grow(lid)
        duplicates.append({
            **tag, "id": lid, "origin": kind, "true_id": t, "nearest_true_id": int(near),
            "own_true_landmark": bool(t == near),
            "own_within_gate": bool(t in truth and np.linalg.norm(est[r] - truth[t]) <= LANDMARK_GATE_M),
            "origin_copies_in_map": final_copies.get(t, 0), "created_step": int(created_step[lid]),
            "visible_updates": int(pf.n_visible[lid]), "hits": int(pf.n_hit[lid]),
            "misses": int(pf.n_visible[lid] - pf.n_hit[lid]),
            "capital": int(book.capital[book_row[lid]]), "confirmed": bool(book.confirmed[book_row[lid]]),
            "partner_alive": partner >= 0 and partner in id_set, "partner_matched": partner in matched,
            "shadow_ruin_step": int(pf.shadow_ruin_step[lid]),
        })
    n_new = int(np.count_nonzero(log["det_association"] == NEW_LANDMARK))
    # The scorer's wrong new-landmark decisions (association_accuracy), to check the count.
    decided = (log["det_association"] >= 0) | (log["det_association"] == NEW_LANDMARK)
    right, _ = association_decisions(log)
    scorer_wrong_new = int(np.count_nonzero(~right[log["det_association"][decided] == NEW_LANDMARK]))
    det_true_new = log["det_true_id"][log["det_association"] == NEW_LANDMARK]
    episode = {**tag, "status": record["status"], "position_rmse_m": record["position_rmse_m"],
               "duplicate_landmarks": record["duplicate_landmarks"], "map_precision": record["map_precision"],
               "association_accuracy": record["association_accuracy"], "new_landmark_decisions": n_new,
               "spurious_births": int(np.count_nonzero(det_true_new < 0)),
               "second_copy_births": len(births),
               "first_copy_births": n_new - int(np.count_nonzero(det_true_new < 0)) - len(births),
               **{f"class_{c}": sum(b["class"] == c for b in births) for c in CLASSES},
               "scorer_wrong_new_decisions": scorer_wrong_new,
               "excess_copies_in_map": sum(max(0, n - 1) for n in final_copies.values()),
               "map_management": pf.config.map_management,
               "deletions": pf.deleted_total, "eta_check": pf.eta_check}
    return {"episode": episode, "births": births, "duplicates": duplicates}


def _quartiles(values: list[float]) -> dict[str, float | None]:
    v = np.asarray([x for x in values if x is not None], dtype=np.float64)
    if v.size == 0:
        return {"n": 0, "q1": None, "median": None, "q3": None}
    q1, med, q3 = np.percentile(v, [25, 50, 75])
    return {"n": int(v.size), "q1": float(q1), "median": float(med), "q3": float(q3)}


def _fmt(q: dict[str, Any], digits: int = 2) -> str:
    if not q["n"]:
        return "-"
    return f"{q['median']:.{digits}f} [{q['q1']:.{digits}f}, {q['q3']:.{digits}f}]"


def summarise(episodes: list[dict[str, Any]], births: list[dict[str, Any]], duplicates: list[dict[str, Any]],
              filters: list[str], scenarios: list[str]) -> dict[str, Any]:
    """The tables: classification per filter and world, distributions, duplicates' origins and survival."""
    deg = np.degrees(1.0)
    table = []
    for name in filters:
        for world in [*scenarios, "all"]:
            eps = [e for e in episodes if e["filter"] == name and world in (e["scenario"], "all")]
            second = sum(e["second_copy_births"] for e in eps)
            row = {"filter": name, "scenario": world, "episodes": len(eps),
                   "new_landmark_decisions": sum(e["new_landmark_decisions"] for e in eps),
                   "first_copy_births": sum(e["first_copy_births"] for e in eps),
                   "spurious_births": sum(e["spurious_births"] for e in eps), "second_copy_births": second,
                   **{f"class_{c}": sum(e[f"class_{c}"] for e in eps) for c in CLASSES}}
            row.update({f"share_{c}": row[f"class_{c}"] / second if second else None for c in CLASSES})
            table.append(row)
    dist = []
    for name in filters:
        for group, classes in (("b+c", ("b", "c")), ("c", ("c",)), ("a", ("a",))):
            bs = [b for b in births if b["filter"] == name and b["class"] in classes]
            row = {"filter": name, "classes": group, "births": len(bs),
                   "copy_age_s": _quartiles([b["copy_age_s"] for b in bs]),
                   "copy_error_m": _quartiles([b["copy_error_m"] for b in bs]),
                   "pose_error_m": _quartiles([b["pose_error_m"] for b in bs]),
                   "heading_error_deg": _quartiles([abs(b["heading_error_rad"]) * deg for b in bs])}
            if group != "a":
                row.update(
                    eta=_quartiles([b["eta"] for b in bs]),
                    nu_deg=_quartiles([b["nu_rad"] * deg for b in bs]),
                    nu_over_meas_sigma=_quartiles([b["nu_rad"] / b["meas_sigma_rad"] for b in bs]),
                    nu_over_sigma=_quartiles([b["nu_rad"] / b["sigma_rad"] for b in bs]),
                    sigma_deg=_quartiles([b["sigma_rad"] * deg for b in bs]),
                    meas_sigma_deg=_quartiles([b["meas_sigma_rad"] * deg for b in bs]),
                    spread_share=_quartiles([b["spread_share"] for b in bs]),
                    nu_mean_pose_part_deg=_quartiles([abs(b["nu_pose_part_rad"]) * deg for b in bs]),
                    nu_mean_landmark_part_deg=_quartiles([abs(b["nu_landmark_part_rad"]) * deg for b in bs]),
                    landmark_part_larger=(sum(abs(b["nu_landmark_part_rad"]) > abs(b["nu_pose_part_rad"]) for b in bs)
                                          / len(bs) if bs else None),
                )
            else:
                row.update(
                    out_of_fov_all=(sum(b["fraction_out_of_fov"] == 1.0 for b in bs) / len(bs) if bs else None),
                    beyond_range_all=(sum(b["fraction_beyond_range"] == 1.0 for b in bs) / len(bs) if bs else None),
                )
            dist.append(row)
    origins = []
    for name in filters:
        ds = [d for d in duplicates if d["filter"] == name]
        n = len(ds)
        kinds = ["second-a", "second-b", "second-c", "second-d", "first", "spurious"]
        modes = {e["map_management"] for e in episodes if e["filter"] == name}
        row = {"filter": name, "duplicates": n, "map_management": modes.pop() if len(modes) == 1 else "mixed",
               "duplicates_per_episode": n / max(1, sum(e["filter"] == name for e in episodes)),
               **{k: sum(d["origin"] == k for d in ds) for k in kinds},
               "own_true_landmark": sum(d["own_true_landmark"] for d in ds),
               "own_within_gate": sum(d["own_within_gate"] for d in ds),
               "origin_has_other_copy": sum(d["origin_copies_in_map"] >= 2 for d in ds),
               "excess_copies_in_map": sum(e["excess_copies_in_map"] for e in episodes if e["filter"] == name),
               "never_predicted_visible": sum(d["visible_updates"] == 0 for d in ds),
               "visible_updates": _quartiles([d["visible_updates"] for d in ds]),
               "hit_rate": _quartiles([d["hits"] / d["visible_updates"] for d in ds if d["visible_updates"]]),
               "shadow_hit_count_ruined": sum(d["shadow_ruin_step"] >= 0 for d in ds),
               "confirmed": sum(d["confirmed"] for d in ds),
               "capital": _quartiles([d["capital"] for d in ds]),
               "partner_matched": sum(d["partner_matched"] for d in ds),
               "deletions": sum(e["deletions"] for e in episodes if e["filter"] == name)}
        origins.append(row)
    return {"classification": table, "distributions": dist, "duplicates": origins}


def print_tables(summary: dict[str, Any]) -> None:
    print("second copies: new-landmark decisions on a detection whose true landmark has a live copy")
    print(f"{'filter':>9} {'world':>9} {'eps':>4} {'new':>6} {'first':>6} {'spur':>5} {'second':>6} "
          + " ".join(f"{c:>12}" for c in CLASSES))
    for r in summary["classification"]:
        shares = {c: "-" if r["share_" + c] is None else f"{r['share_' + c]:.3f}" for c in CLASSES}
        cells = " ".join(f"{r['class_' + c]:>5} {shares[c]:>6}" for c in CLASSES)
        print(f"{r['filter']:>9} {r['scenario']:>9} {r['episodes']:>4} {r['new_landmark_decisions']:>6} "
              f"{r['first_copy_births']:>6} {r['spurious_births']:>5} {r['second_copy_births']:>6} {cells}")
    for c in CLASSES:
        print(f"  {c}: {CLASS_NAMES[c]}")
    print("\ndistributions at the birth: median [q1, q3]")
    keys = [("eta", "eta", 1), ("|nu| deg", "nu_deg", 3), ("|nu|/meas sigma", "nu_over_meas_sigma", 1),
            ("|nu|/sigma", "nu_over_sigma", 1), ("sigma deg", "sigma_deg", 3), ("meas sigma deg", "meas_sigma_deg", 3),
            ("spread share of sigma^2", "spread_share", 3), ("mean-state |nu|: pose part deg", "nu_mean_pose_part_deg", 3),
            ("mean-state |nu|: landmark part deg", "nu_mean_landmark_part_deg", 3),
            ("copy position error m", "copy_error_m", 2), ("copy age s", "copy_age_s", 1), ("robot position error m", "pose_error_m", 2),
            ("robot |heading error| deg", "heading_error_deg", 2)]
    for r in summary["distributions"]:
        print(f"{r['filter']} class {r['classes']}: {r['births']} births")
        for label, key, digits in keys:
            if key in r:
                print(f"  {label:>36}: {_fmt(r[key], digits)}")
        if "landmark_part_larger" in r and r["landmark_part_larger"] is not None:
            print(f"  {'landmark part > pose part (share)':>36}: {r['landmark_part_larger']:.3f}")
        if r.get("out_of_fov_all") is not None:
            print(f"  {'copy out of fov for every particle':>36}: {r['out_of_fov_all']:.3f}")
            print(f"  {'copy beyond range for every particle':>36}: {r['beyond_range_all']:.3f}")
    print("\nfinal duplicates: how they were born, and why they are still there")
    for r in summary["duplicates"]:
        n = max(r["duplicates"], 1)
        print(f"{r['filter']}: {r['duplicates']} duplicates ({r['duplicates_per_episode']:.1f} per episode), "
              f"deletions in all {r['deletions']}")
        for k in ("second-a", "second-b", "second-c", "second-d", "first", "spurious"):
            print(f"  {'born ' + k:>36}: {r[k]:>6} ({r[k] / n:.3f})")
        print(f"  {'nearest true landmark its own':>36}: {r['own_true_landmark']:>6} ({r['own_true_landmark'] / n:.3f})")
        print(f"  {'own true landmark within the gate':>36}: {r['own_within_gate']:>6} ({r['own_within_gate'] / n:.3f})")
        print(f"  {'its true id has another map copy':>36}: {r['origin_has_other_copy']:>6} "
              f"({r['origin_has_other_copy'] / n:.3f}); excess copies in the maps {r['excess_copies_in_map']}")
        print(f"  {'never predicted visible after birth':>36}: {r['never_predicted_visible']:>6} "
              f"({r['never_predicted_visible'] / n:.3f})")
        print(f"  {'predicted-visible updates':>36}: {_fmt(r['visible_updates'], 0)}")
        print(f"  {'hits / predicted-visible updates':>36}: {_fmt(r['hit_rate'], 3)}")
        if r["map_management"] == "none":
            print(f"  {'a shadow hit count would delete':>36}: {r['shadow_hit_count_ruined']:>6} "
                  f"({r['shadow_hit_count_ruined'] / n:.3f})")
        else:
            print(f"  {'confirmed':>36}: {r['confirmed']:>6}; capital {_fmt(r['capital'], 0)}; "
                  f"pair partner matched {r['partner_matched']}")


def main(argv: list[str] | None = None) -> None:
    args, scenarios, filters = parse_episode_grid(
        "Why the particle filters create second copies of landmarks they already have.", argv, FILTERS,
        json_help="also write the episodes and the tables as JSON",
    )
    jobs = [(sc, f, s, args.particles, args.max_steps) for f in filters for sc in scenarios for s in range(args.seeds)]
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        results = list(pool.map(run_one, jobs))
    episodes = [r["episode"] for r in results]
    births = [b for r in results for b in r["births"]]
    duplicates = [d for r in results for d in r["duplicates"]]
    summary = summarise(episodes, births, duplicates, filters, scenarios)
    print_tables(summary)
    if args.json:
        write_json(args.json, {"episodes": episodes, "births": births, "duplicates": duplicates, "summary": summary})


if __name__ == "__main__":
    main()
