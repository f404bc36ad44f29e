"""An episode as an MP4: camera strip, top-down world and particle clouds, step by step.

The video is made by *re-running* the episode (``scenarios.runner.run_episode`` with a
per-step observer): the episode is deterministic in its ``EpisodeSpec``, so the replay is
the recorded episode, and ``video_from_results`` checks that by comparing the replay's
score record with the one in ``episodes.jsonl`` (all fields but the wall-time costs).
Per-step particle clouds are never stored; each frame is drawn as the step happens
(``scenarios.video_frame``) and written to a file that is read back when it is closed
(``scenarios.video_file``). The filter's snapshot is mapped out of the filter frame with
the true start pose, as the runner does for its log. With ``--stride K`` every K-th step
is drawn, and always the last step (the episode's final state, the one its scores
describe).

Command line (``bearing-slam video ...``)::

    bearing-slam video DIR --scenario Office --filter modified --seed 0 [--out FILE.mp4]
        [--particles N] [--measurements SOURCE] [--set FIELD=VALUE ...] [--max-steps T] [--root-seed S]
        (these pick among the folder's episodes of that scenario, filter and seed)
    bearing-slam video --scenario Office --filter modified [--particles 500]
        [--measurements frontend[:FIELD=VALUE,...]|oracle[:correlation=RHO]] [--set FIELD=VALUE ...] [--root-seed S]
        [--seed 0] [--max-steps T] --out FILE.mp4
    common: [--fps F] [--stride K] [--width-px W]
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import os
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from scenarios.episode_log import create_beside
from scenarios.plots import GENERIC_ELLIPSE_LABEL, ellipse_label as plots_ellipse_label
from scenarios.scoring import COST_FIELDS
from scenarios.video_file import MIN_FPS, VideoInfo, VideoSink
from scenarios.video_frame import FRAME_WIDTH_PX, FrameState, WorldView, frame_size, map_panel_px, render_frame

VIDEOS_DIR = "videos"


# --------------------------------------------------------------------------- replay


class EpisodeRecorder:
    """The ``run_episode`` observer that draws and writes one frame per kept step.

    Every ``stride``-th step is drawn as it happens; ``finish()``, called after the
    episode, draws the last step if the stride skipped it (the episode's final state,
    the one its scores describe, is always in the video).

    Args:
        sink: the open video.
        view: the world fitted to the map panel.
        camera: the env's ``CameraModel`` (field of view of the drawn rays).
        dt_s: env step length, seconds.
        caption: header text naming the episode.
        stride: keep every ``stride``-th step (step 0 and the last step always).
        width_px: frame width.
        ellipse_label: what the map's 2-sigma ellipses are, for the legend
            (``scenarios.plots.ellipse_label(filter)``).
    """

    def __init__(self, sink: VideoSink, view: WorldView, camera: Any, dt_s: float, caption: str,
                 stride: int = 1, width_px: int = FRAME_WIDTH_PX,
                 ellipse_label: str = GENERIC_ELLIPSE_LABEL) -> None:
        if int(stride) != stride or stride < 1:
            raise ValueError(f"video stride must be an integer >= 1, got {stride!r}")
        self.sink, self.view, self.camera = sink, view, camera
        self.dt_s, self.caption, self.stride, self.width_px = float(dt_s), caption, int(stride), int(width_px)
        self.ellipse_label = ellipse_label
        self._start: np.ndarray | None = None
        self._true: list[np.ndarray] = []
        self._est: list[np.ndarray] = []
        self._pending: tuple | None = None  # the latest step, when the stride skipped it

    def __call__(self, step: int, obs: Mapping[str, Any], info: Mapping[str, Any], filt: Any, labelled: Any) -> None:
        from scenarios.runner import to_world_poses

        true_pose = np.asarray(info["pose"], dtype=np.float64)
        if self._start is None:
            self._start = true_pose.copy()  # the filter frame's origin (see scenarios.runner)
        est = filt.estimate()
        est_pose = to_world_poses(np.asarray(est.pose_mean, dtype=np.float64), self._start)
        self._true.append(true_pose[:2])
        self._est.append(est_pose[:2])
        latest = (step, obs, info, filt, labelled, est, true_pose, est_pose)
        if step % self.stride:
            # Not drawn, but it may be the episode's last step: ``finish`` then draws it
            # from these same objects (the filter is not updated after its last step).
            self._pending = latest
            return
        self._pending = None
        self._draw(self._state(*latest))

    def finish(self) -> None:
        """Draw the last step if the stride skipped it (call once, after the episode)."""
        if self._pending is not None:
            self._draw(self._state(*self._pending))
            self._pending = None

    def _state(self, step: int, obs: Mapping[str, Any], info: Mapping[str, Any], filt: Any, labelled: Any,
               est: Any, true_pose: np.ndarray, est_pose: np.ndarray) -> FrameState:
        """The frame of the latest step (the paths so far end there)."""
        from scenarios.runner import to_world_covs, to_world_points, to_world_poses

        snap = filt.snapshot()
        diag = filt.diagnostics()
        return FrameState(
            step=int(step),
            time_s=step * self.dt_s,
            strip=np.asarray(obs["strip"]),
            detection_columns_px=np.asarray(labelled.detections.column_px, dtype=np.float64),
            true_columns_px=np.asarray(info["visible_columns_px"], dtype=np.float64).reshape(-1),
            true_path=np.asarray(self._true),
            est_path=np.asarray(self._est),
            true_pose=true_pose,
            est_pose=est_pose,
            particle_pose=to_world_poses(np.asarray(snap.pose, dtype=np.float64), self._start),
            particle_landmarks=to_world_points(np.asarray(snap.landmarks, dtype=np.float64).reshape(-1, 2),
                                               self._start),
            map_means=to_world_points(np.asarray(est.landmark_means, dtype=np.float64).reshape(-1, 2), self._start),
            map_covs=to_world_covs(np.asarray(est.landmark_covs, dtype=np.float64).reshape(-1, 2, 2), self._start),
            ess_ratio=_last(diag.get("ess_ratio")),
            landmark_diversity=_last(diag.get("landmark_diversity")),
        )

    def _draw(self, state: FrameState) -> None:
        self.sink.write(render_frame(self.view, state, self.caption, width_px=self.width_px,
                                     hfov_rad=self.camera.hfov_rad, ellipse_label=self.ellipse_label))


def _last(values: Any) -> float:
    arr = np.asarray([] if values is None else values, dtype=np.float64).reshape(-1)
    return float(arr[-1]) if arr.size else float("nan")


def expected_frames(steps: int, stride: int) -> int:
    """Frames of an episode of ``steps`` env steps (rows ``0..steps``) kept every
    ``stride``, and the last step when the stride does not divide ``steps``."""
    return steps // stride + 1 + (1 if steps % stride else 0)


def write_episode_video(spec: Any, path: Path, *, fps: float | None = None, stride: int = 1,
                        width_px: int = FRAME_WIDTH_PX, caption: str | None = None) -> tuple[VideoInfo, dict[str, Any]]:
    """Re-run one episode and write its MP4.

    Args:
        spec: a ``scenarios.runner.EpisodeSpec``.
        path: the ``.mp4`` to write.
        fps: frames per second, in [MIN_FPS, MAX_FPS]; default real time, ``1 / (dt_s *
            stride)`` (``MIN_FPS`` at the least).
        stride: draw every ``stride``-th step (and step 0 and the last step).
        width_px: frame width (the height follows, see ``frame_size``).
        caption: the episode's name in every frame's header (default ``<scenario> /
            <filter> / seed <k>``).

    Returns:
        ``(info, record)``: the verified video (``info.frames == expected_frames(steps,
        stride)``) and the replay's score record.
    """
    from threadpoolctl import threadpool_limits

    from envs import BearingSlamEnv
    from scenarios.runner import run_episode
    from scenarios.schema import scenario_for

    if isinstance(stride, bool) or int(stride) != stride or stride < 1:  # before the fps it sets
        raise ValueError(f"video stride must be an integer >= 1, got {stride!r}")
    scenario = scenario_for(spec.scenario)
    env = BearingSlamEnv(scenario)
    try:
        base = env.unwrapped
        walls = np.asarray(base.walls, dtype=np.float64)
        landmarks = np.asarray(base.landmark_positions, dtype=np.float64)
        camera, dt_s = base.camera, float(base.dt_s)
    finally:
        env.close()
    if caption is None:
        caption = f"{Path(spec.scenario).stem if spec.scenario.endswith('.toml') else spec.scenario} / " \
                  f"{spec.filter} / seed {spec.seed_index}"
    view = WorldView.fit(walls, landmarks, map_panel_px(width_px, caption=caption))
    # Real time, unless a huge stride would make it slower than the writer takes.
    rate = max(1.0 / (dt_s * stride), MIN_FPS) if fps is None else float(fps)
    with VideoSink(path, rate, frame_size(width_px, caption=caption)) as sink:
        recorder = EpisodeRecorder(sink, view, camera, dt_s, caption, stride, width_px,
                                   ellipse_label=plots_ellipse_label(spec.filter))
        # One BLAS thread, as a batch's episode has: more only compete for the cores.
        with threadpool_limits(limits=1):
            record, _ = run_episode(spec, observer=recorder)
        recorder.finish()
        info = sink.close()
    want = expected_frames(int(record["steps"]), stride)
    if info.frames != want:
        raise RuntimeError(f"video {path} has {info.frames} frames, expected {want} for {record['steps']} steps")
    return info, record


# ------------------------------------------------------------------- results folder

#: Record fields that may differ between a run and its replay (wall times, log path).
_UNREPEATABLE = (*COST_FIELDS, "log")


def spec_from_record(record: Mapping[str, Any]) -> Any:
    """The ``EpisodeSpec`` that reproduces a recorded episode."""
    from scenarios.runner import EpisodeSpec, overrides_from_text

    return EpisodeSpec(
        scenario=record["scenario"], filter=record["filter"], particles=int(record["particles"]),
        source=record.get("source") or "frontend", overrides=overrides_from_text(record.get("overrides")),
        seed=int(record.get("root_seed") or 0), seed_index=int(record.get("seed_index", record["seed"])),
        max_steps=record.get("max_steps"),
    )


#: The option of ``bearing-slam video`` that picks each setting among a folder's episodes.
_SELECTING_OPTIONS = {"particles": "--particles", "source": "--measurements", "overrides": "--set",
                      "max_steps": "--max-steps", "root_seed": "--root-seed"}
#: The record values of an episode run without ``--set`` and ``--max-steps``.
_PLAIN = {"overrides": "", "max_steps": None}


def _what_it_holds(rows: Sequence[Mapping[str, Any]], wanted: Mapping[str, Any]) -> str:
    """``"; it holds filter 'modified', 'standard' (did you mean ...)"``: the values of the
    first of ``wanted``'s fields (in order) that no record of ``rows`` matching the fields
    before it has, with the option that picks them; ``""`` if every field matches."""
    from filter.config import did_you_mean

    options = {"scenario": "--scenario", "filter": "--filter", "seed": "--seed", **_SELECTING_OPTIONS}
    for field, value in wanted.items():
        kept = [r for r in rows if r.get(field) == value]
        if not kept:
            held = sorted({r.get(field) for r in rows}, key=lambda v: (str(type(v)), v if v is not None else 0))
            shown = ", ".join("(none)" if h in ("", None) else repr(h) for h in held[:20])
            if len(held) > 20:
                shown += f", ... ({len(held)} in all)"
            hint = did_you_mean(value, [h for h in held if isinstance(h, str)]) if isinstance(value, str) else ""
            return f"; it holds {options.get(field, field)} {shown}{hint}" if held else ""
        rows = kept
    return ""


def find_record(results_dir: Path, scenario: str, filter_name: str, seed: int,
                select: Mapping[str, Any] | None = None,
                rows: Sequence[Mapping[str, Any]] | None = None) -> dict[str, Any]:
    """The ok record of one episode in a results folder.

    Args:
        select: record fields among ``results.VARIANT_FIELDS`` (``particles``, ``source``,
            ``overrides``, ``max_steps``, ``root_seed``) and the value each must have
            (``source`` and ``overrides`` spelled canonically), to pick among several.
        rows: the folder's records as ``results.load_episodes`` reads them, if the caller
            has them (else they are read here).

    Of several matches, overrides and step cap that ``select`` does not name and that
    differ among them are taken as none (as ``run`` without ``--set`` or ``--max-steps``
    runs them), when that leaves one.

    Raises:
        ValueError: no such ok episode (naming, for the first of scenario, filter, seed
            and ``select`` that no record has, the values the folder holds), or several
            match (naming the settings that tell them apart and the options that pick them).
    """
    from scenarios.episode_keys import canonical_scenario
    from scenarios.result_store import EPISODES_JSONL
    from scenarios.results import load_episodes, varying_fields

    scenario = canonical_scenario(scenario)  # as the folder's records are read
    select = dict(select or {})
    every = list(load_episodes(results_dir) if rows is None else rows)
    rows = [r for r in every
            if r["scenario"] == scenario and r["filter"] == filter_name and r["seed"] == seed
            and all(r.get(k) == v for k, v in select.items())]
    where = Path(results_dir) / EPISODES_JSONL
    ok = [r for r in rows if r["status"] == "ok"]
    chosen = "".join(f" {k}={v!r}" for k, v in select.items())
    if not ok:
        what = "only a failed episode" if rows else "no episode"
        held = "" if rows else _what_it_holds(every, {"scenario": scenario, "filter": filter_name, "seed": seed,
                                                      **select})
        raise ValueError(f"{where} has {what} for scenario={scenario!r} filter={filter_name!r} seed={seed}{chosen}"
                         f"{held}")
    if len(ok) > 1:
        # As in ``run``, no --set means no overrides and no --max-steps the whole route:
        # the plain episode, when the folder holds it beside its variants.
        # Only the settings that tell the matches apart: a step cap they all share does
        # not make the episode without overrides a variant.
        differ = varying_fields(ok)
        plain = [r for r in ok if all(r.get(k) == v for k, v in _PLAIN.items() if k not in select and k in differ)]
        if len(plain) == 1:
            return plain[0]
        apart = "; ".join(f"{f} {sorted({json.dumps(r.get(f)) for r in ok})}: pick with {_SELECTING_OPTIONS[f]}"
                          for f in differ)
        raise ValueError(f"{where} has {len(ok)} ok episodes for scenario={scenario!r} filter={filter_name!r} "
                         f"seed={seed}{chosen} ({apart})")
    return ok[0]


def video_from_results(results_dir: Path, scenario: str, filter_name: str, seed: int, *,
                       out: Path | None = None, select: Mapping[str, Any] | None = None, fps: float | None = None,
                       stride: int = 1, width_px: int = FRAME_WIDTH_PX) -> VideoInfo:
    """Replay a recorded episode of a results folder into an MP4 and check the replay.

    The default file is ``DIR/videos/<scenario>__<filter>__seed<seed>.mp4`` (the
    scenario's stem as the report's plots name it: ``a_2`` for the second of two files
    named ``a.toml``); ``select``
    picks among several episodes of that scenario, filter and seed (``find_record``), and
    then the settings that tell them apart are in the file's name and the frames' caption
    (``__source_frontend_merge_ramps_true``; a long one cut, see ``_label_stem``). The
    video is written to a temporary file beside ``out`` and moved there once the replay
    checks, so a file already there is kept if it does not.

    Raises:
        ValueError: the episode is not in the folder, its scenario file is not found from
            here or was edited since the run, or ``out`` is not a ``.mp4`` file.
        RuntimeError: the replay's scores differ from the recorded ones (naming the fields);
            no video is then written.
    """
    from scenarios.report import display_name, file_stems
    from scenarios.result_store import check_scenario_file_here, check_scenario_file_unchanged
    from scenarios.results import load_episodes

    if out is not None and (Path(out).suffix.lower() != ".mp4" or Path(out).is_dir()):
        raise ValueError(f"video file must be a file ending in .mp4, got {out}")
    rows = load_episodes(results_dir)  # once: it rescores records older than a score from their logs
    record = find_record(results_dir, scenario, filter_name, seed, select, rows)
    check_scenario_file_here(record["scenario"], results_dir)
    check_scenario_file_unchanged(record["scenario"], results_dir)
    variant, variant_in_name = _variant_labels(rows, record)
    if out is None:
        # Stemmed among the folder's scenarios, as the report's plots are: two files of one
        # name in two folders (a.toml, sub/a.toml) get two videos, not one overwritten.
        scenario_stem = file_stems((r["scenario"] for r in rows if r["status"] == "ok"), shorten=True)
        stem = f"{scenario_stem[record['scenario']]}__{file_stems([filter_name])[filter_name]}__seed{seed}"
        if variant:
            stem += f"__{_label_stem(variant_in_name)}"
        out = Path(results_dir) / VIDEOS_DIR / f"{stem}.mp4"
    out = Path(out)
    caption = f"{display_name(scenario)} / {filter_name} / seed {seed}" + (f" [{variant}]" if variant else "")
    out.parent.mkdir(parents=True, exist_ok=True)
    handle, partial = create_beside(out, ".partial.mp4")  # the video's name, as the folder's other files
    os.close(handle)
    try:
        info, replay = write_episode_video(spec_from_record(record), partial, fps=fps, stride=stride,
                                           width_px=width_px, caption=caption)
        stored = _stored_fields(results_dir, record)
        differ = [k for k in stored if k not in _UNREPEATABLE and k in replay and not _same(record[k], replay[k])]
        if differ:
            # Not a video of the recorded episode: not written rather than mislabelled.
            raise RuntimeError(
                f"replay of {display_name(scenario)} / {filter_name} / seed {seed} differs from the recorded "
                f"episode in {', '.join(differ)}: the code or the scenario changed since the run "
                "(without DIR, bearing-slam video films the episode as the code runs it now)"
            )
        partial.replace(out)
    finally:
        partial.unlink(missing_ok=True)
    return dataclasses.replace(info, path=out)


def _label_stem(label: str) -> str:
    """``label`` as a file-name-safe stem of at most 80 characters (a longer one is cut
    and ends in 8 hex digits of its hash, so that different labels stay apart)."""
    from scenarios.report import file_stems

    stem = file_stems([label])[label]
    if len(stem) <= 80:
        return stem
    return f"{stem[:71]}_{hashlib.sha256(label.encode()).hexdigest()[:8]}"


def _variant_labels(rows: Sequence[Mapping[str, Any]], record: Mapping[str, Any]) -> tuple[str, str]:
    """The settings (``results.VARIANT_FIELDS``) in which ``record`` differs from the
    other ok episodes of its scenario, filter and seed among a folder's ``rows``, as
    ``field=value`` pairs (``""`` when it is the only one): for the caption, as the
    report's group labels spell them, and for the file name, where an empty setting (no
    overrides) reads ``none``: ``overrides`` is all a file name keeps of ``overrides=``,
    and would read as the opposite."""
    from scenarios.results import settings_label, varying_fields

    same = [r for r in rows
            if r["status"] == "ok" and all(r[k] == record[k] for k in ("scenario", "filter", "seed"))]
    fields = varying_fields(same)
    return settings_label(record, fields), settings_label(record, fields, empty="none")


def _stored_fields(results_dir: Path, record: Mapping[str, Any]) -> set[str]:
    """The fields ``record`` carries in the folder's ``episodes.jsonl`` itself (its last
    line for that episode): a score added since the run is recomputed from the episode's
    log when the folder is read, and an older log may lack what it needs (it is then
    null), so only what the run recorded is held against the replay."""
    from scenarios.episode_keys import canonical_settings
    from scenarios.result_store import EPISODES_JSONL
    from scenarios.results import VARIANT_FIELDS

    identity = ("scenario", "filter", "seed", *VARIANT_FIELDS)
    fields: set[str] = set(record)
    for line in (Path(results_dir) / EPISODES_JSONL).read_text(encoding="utf-8").splitlines():
        try:
            row = canonical_settings(json.loads(line))
        except (json.JSONDecodeError, TypeError, AttributeError):
            continue  # load_episodes, which found the record, has judged the file
        if all(row.get(k) == record.get(k) for k in identity):
            fields = set(row)
    return fields


def _same(a: Any, b: Any) -> bool:
    """Equal as recorded in JSON (floats to round-trip precision)."""
    return json.dumps(a) == json.dumps(b)


# ---------------------------------------------------------------------- command line


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        # The CLI prints a ValueError as one line with exit status 2.
        raise ValueError(f"video: {message}")


def add_video_arguments(p: argparse.ArgumentParser) -> None:
    """The ``video`` options, for a parser or a subcommand parser (then call ``run_video``)."""
    from scenarios.cli import _assignment, non_negative_int, positive_int, measurement_source

    p.add_argument("dir", type=Path, nargs="?", help="results folder holding the episode (else --out is required)")
    p.add_argument("--scenario", required=True,
                   help="built-in name, shipped variant (e.g. Office-images-x8) or .toml file")
    p.add_argument("--filter", default="modified", help="filter name (default %(default)s)")
    p.add_argument("--seed", type=non_negative_int, default=0, help="seed index of the episode (default 0)")
    p.add_argument("--particles", type=int, default=None, help="N (default 500 without DIR; picks among several in DIR)")
    p.add_argument("--measurements", type=measurement_source, default=None,
                   help="frontend, frontend:FIELD=VALUE,..., oracle or oracle:correlation=RHO (default frontend; "
                        "with DIR, like --particles, --set, --max-steps and --root-seed, it picks among the "
                        "folder's episodes)")
    p.add_argument("--set", dest="overrides", type=_assignment, action="append", default=[], metavar="FIELD=VALUE",
                   help="filter-config override (repeatable; with DIR it picks among the folder's episodes)")
    p.add_argument("--root-seed", type=non_negative_int, default=None, help="root seed (default 0)")
    p.add_argument("--max-steps", type=positive_int, default=None,
                   help="cap on env steps (default none: the whole route)")
    p.add_argument("--out", type=Path, default=None, help="the .mp4 (default DIR/videos/...)")
    p.add_argument("--fps", type=float, default=None, help="frames per second (default real time)")
    p.add_argument("--stride", type=positive_int, default=1, help="draw every K-th step, and the last (default 1)")
    p.add_argument("--width-px", type=int, default=FRAME_WIDTH_PX, help="frame width (default %(default)s)")


def build_parser() -> argparse.ArgumentParser:
    """The ``bearing-slam video`` parser."""
    p = _Parser(prog="bearing-slam video", description="Export one episode as an MP4 (strip, world, particles).")
    add_video_arguments(p)
    return p


def main_video(argv: Sequence[str]) -> int:
    """``bearing-slam video ARGS``: parse ``argv`` and ``run_video``."""
    return run_video(video_arguments(argv))


def video_arguments(argv: Sequence[str]) -> argparse.Namespace:
    """Parse ``bearing-slam video``'s arguments and check them before any episode runs:
    DIR or ``--out``, the scenario, and without DIR the filter and its ``--set``
    overrides (beside DIR the settings given pick among its records: ``find_record``).

    Raises:
        ValueError: a bad or contradictory argument (``UsageError`` for a filter).
    """
    from scenarios.cli import check_factories, validate_filters
    from scenarios.schema import scenario_for

    args = build_parser().parse_args(list(argv))
    if args.dir is not None:
        return args  # the settings given pick among the folder's records (run_video)
    if args.out is None:
        raise ValueError("video: give a results folder DIR or --out FILE.mp4")
    scenario_for(args.scenario)
    particles = 500 if args.particles is None else args.particles
    validate_filters([args.filter], particles, args.overrides)
    check_factories([args.filter], args.scenario, particles, args.overrides)
    return args


def _selection(args: argparse.Namespace) -> dict[str, Any]:
    """The record fields the settings given beside DIR pick (those not given pick none)."""
    from scenarios.episode_keys import canonical_overrides
    from scenarios.runner import EpisodeSpec

    select: dict[str, Any] = {"particles": args.particles, "source": args.measurements,
                              "max_steps": args.max_steps, "root_seed": args.root_seed}
    if args.overrides:
        spec = EpisodeSpec(scenario=args.scenario, filter=args.filter,
                           overrides=canonical_overrides(args.filter, tuple(args.overrides)))
        select["overrides"] = spec.overrides_text
    return {k: v for k, v in select.items() if v is not None}


def run_video(args: argparse.Namespace) -> int:
    """Write the video ``video_arguments`` parsed; print its path and frame count; return 0.

    Raises:
        ValueError: an episode not in the results folder.
    """
    if args.dir is not None:
        info = video_from_results(args.dir, args.scenario, args.filter, args.seed, out=args.out,
                                  select=_selection(args), fps=args.fps, stride=args.stride,
                                  width_px=args.width_px)
    else:
        from scenarios.runner import EpisodeSpec

        spec = EpisodeSpec(scenario=args.scenario, filter=args.filter,
                           particles=500 if args.particles is None else args.particles,
                           source=args.measurements or "frontend", overrides=tuple(args.overrides),
                           seed=args.root_seed or 0, seed_index=args.seed, max_steps=args.max_steps)
        info, _ = write_episode_video(spec, args.out, fps=args.fps, stride=args.stride, width_px=args.width_px)
    print(f"{info.path} ({info.frames} frames, {info.width_px}x{info.height_px}, {info.fps:g} fps)")
    return 0
