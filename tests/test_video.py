"""MP4 export: the writer's frame count and size are checked by reading the file back;
which episode a video picks; one short real episode is replayed into a video and its
scores match the original run."""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import cv2
import numpy as np
import pytest

from scenarios import plots, video, video_file, video_frame
from scenarios.runner import EpisodeSpec, run_episode
from scenarios.schema import scenario_for


def _read_back(path: Path) -> list[np.ndarray]:
    capture = cv2.VideoCapture(str(path))
    frames = []
    while True:
        ok, frame = capture.read()
        if not ok:
            break
        frames.append(frame)
    capture.release()
    return frames


def test_write_video_frame_count_size_and_content(tmp_path: Path) -> None:
    levels = [20, 120, 220, 60, 180]
    frames = [np.full((120, 160, 3), level, dtype=np.uint8) for level in levels]
    info = video_file.write_video(frames, tmp_path / "grey.mp4", fps=5.0)
    assert (info.frames, info.width_px, info.height_px, info.fps) == (5, 160, 120, 5.0)
    back = _read_back(info.path)
    assert len(back) == 5
    # Lossy codec: each frame's mean grey within a few levels of what was written.
    np.testing.assert_allclose([f.mean() for f in back], levels, atol=4.0)


def test_writer_rejects_bad_input(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="no frames"):
        video_file.write_video([], tmp_path / "empty.mp4", fps=5.0)
    with pytest.raises(ValueError, match=r"must end in \.mp4"):
        video_file.VideoSink(tmp_path / "x.avi", 5.0, (64, 48))
    with pytest.raises(ValueError, match="fps"):
        video_file.VideoSink(tmp_path / "x.mp4", 0.0, (64, 48))
    good = np.zeros((48, 64, 3), np.uint8)
    with pytest.raises(ValueError, match=r"shape \(48, 64, 3\)"):
        video_file.write_video([good, np.zeros((48, 60, 3), np.uint8)], tmp_path / "mixed.mp4", fps=5.0)
    assert not (tmp_path / "mixed.mp4").exists()  # no half-written file left


def test_verify_video_catches_a_wrong_count(tmp_path: Path) -> None:
    info = video_file.write_video([np.zeros((48, 64, 3), np.uint8)] * 3, tmp_path / "three.mp4", fps=5.0)
    with pytest.raises(RuntimeError, match=r"three.mp4 reads back as 3 frames of 64x48, expected 4"):
        video_file.verify_video(info.path, 4, (64, 48))
    with pytest.raises(RuntimeError, match="cannot open"):
        video_file.verify_video(tmp_path / "missing.mp4", 1, (64, 48))


_WALLS = np.array([[0.0, 0.0, 6.0, 0.0], [6.0, 0.0, 6.0, 4.0], [6.0, 4.0, 0.0, 4.0], [0.0, 4.0, 0.0, 0.0]])


def _state(rng: np.random.Generator, step: int) -> video_frame.FrameState:
    landmarks = np.array([[1.0, 3.0], [5.0, 3.0]])
    pose = np.array([1.0 + 0.1 * step, 1.0, 0.3])
    return video_frame.FrameState(
        step=step, time_s=0.1 * step,
        strip=rng.integers(0, 256, (32, 320), dtype=np.uint8),
        detection_columns_px=np.array([40.5]), true_columns_px=np.array([41.0]),
        true_path=np.array([[1.0, 1.0], pose[:2]]), est_path=np.array([[1.0, 1.0], pose[:2] + 0.1]),
        true_pose=pose, est_pose=pose + 0.1,
        particle_pose=pose + rng.normal(0.0, 0.1, (50, 3)),
        particle_landmarks=landmarks[None] + rng.normal(0.0, 0.1, (50, 2, 2)),
        map_means=landmarks + 0.05, map_covs=np.stack([np.eye(2) * 0.02] * 2),
        ess_ratio=0.5, landmark_diversity=float("nan"),
    )


def test_render_frame_size_determinism_and_particles_drawn() -> None:
    caption = "Box / f / seed 0"
    view = video_frame.WorldView.fit(_WALLS, np.array([[1.0, 3.0], [5.0, 3.0]]), video_frame.map_panel_px(640, caption=caption))
    a = video_frame.render_frame(view, _state(np.random.default_rng(3), 4), caption, width_px=640, hfov_rad=1.0)
    b = video_frame.render_frame(view, _state(np.random.default_rng(3), 4), caption, width_px=640, hfov_rad=1.0)
    assert a.shape == (video_frame.frame_size(640, caption=caption)[1], 640, 3) and a.dtype == np.uint8
    assert np.array_equal(a, b)
    # Orange pose-particle dots appear in the map panel.
    assert np.all(a == np.array(video_frame._POSE_PARTICLE, np.uint8), axis=-1).sum() > 50
    for width in (321, 318, 3842, 10**5):
        with pytest.raises(ValueError, match=r"even integer in \[320, 3840\]"):
            video_frame.frame_size(width)


@pytest.mark.parametrize("fps", [0.0, -1.0, float("nan"), float("inf"), 0.001, 1e5])
def test_a_frame_rate_the_writer_cannot_take_is_named(fps: float, tmp_path: Path) -> None:
    # Past ~65 535 fps (or below ~0.002) OpenCV only said it could not open the file.
    with pytest.raises(ValueError, match=r"video fps must be in \[0.01, 1000\]"):
        video_file.VideoSink(tmp_path / "x.mp4", fps, (320, 240))
    assert not (tmp_path / "x.mp4").exists()


def test_a_huge_stride_keeps_the_default_frame_rate_in_the_writers_range(tmp_path: Path) -> None:
    spec = EpisodeSpec("Corridor", particles=10, source="oracle", max_steps=3)
    info, _ = video.write_episode_video(spec, tmp_path / "v.mp4", stride=10**6, width_px=320)
    assert info.fps == pytest.approx(video_file.MIN_FPS) and info.frames == 2


def test_the_replay_runs_on_one_blas_thread_as_a_batch_episode_does(tmp_path: Path, monkeypatch) -> None:
    import scenarios.runner
    from threadpoolctl import threadpool_info, threadpool_limits

    seen = []
    original = scenarios.runner.run_episode

    def counting(*args, **kwargs):
        seen.append({lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"})
        return original(*args, **kwargs)

    monkeypatch.setattr(scenarios.runner, "run_episode", counting)
    with threadpool_limits(limits=2):  # more than one to start from, whatever the machine's default
        video.write_episode_video(EpisodeSpec("Corridor", particles=10, source="oracle", max_steps=3),
                                  tmp_path / "v.mp4", stride=10**6, width_px=320)
    assert seen == [{1}]


def test_world_view_maps_corners_inside_the_panel() -> None:
    view = video_frame.WorldView.fit(np.array([[0.0, 0.0, 10.0, 5.0]]), np.zeros((0, 2)), (400, 300))
    px = view.to_px(np.array([[0.0, 0.0], [10.0, 5.0]]))
    assert np.all((px >= 0) & (px <= [[400, 300]]))
    assert px[0, 1] > px[1, 1]  # world y up is image y down
    with pytest.raises(ValueError, match="finite walls or landmarks"):
        video_frame.WorldView.fit(np.zeros((0, 4)), np.zeros((0, 2)), (400, 300))


def test_episode_video_replays_the_recorded_episode(tmp_path: Path) -> None:
    spec = EpisodeSpec(scenario="Corridor", filter="modified", particles=40, source="oracle", max_steps=12)
    record, _ = run_episode(spec)
    out = tmp_path / "results"
    out.mkdir()
    (out / "episodes.jsonl").write_text(json.dumps(record) + "\n")
    info = video.video_from_results(out, "Corridor", "modified", 0, stride=3, width_px=640)
    assert info.path == out / "videos" / "Corridor__modified__seed0.mp4"
    assert info.frames == video.expected_frames(record["steps"], 3) == 12 // 3 + 1
    assert (info.width_px, info.height_px) == video_frame.frame_size(640, caption="Corridor / modified / seed 0")
    assert len(_read_back(info.path)) == info.frames
    dt_s = scenario_for("Corridor").dt_s
    assert info.fps == pytest.approx(1.0 / (dt_s * 3), rel=1e-3)  # real time by default

    # A record that the code cannot reproduce is reported, naming the differing field.
    (out / "episodes.jsonl").write_text(json.dumps(dict(record, position_rmse_m=123.0)) + "\n")
    with pytest.raises(RuntimeError, match="differs from the recorded episode in position_rmse_m"):
        video.video_from_results(out, "Corridor", "modified", 0, out=tmp_path / "x.mp4", stride=6, width_px=640)
    assert not (tmp_path / "x.mp4").exists()
    with pytest.raises(ValueError, match="no episode for scenario='Office'"):
        video.video_from_results(out, "Office", "modified", 0)


def test_two_scenario_files_of_one_name_get_two_videos(tmp_path: Path) -> None:
    """``a.toml`` and ``sub/a.toml`` (two worlds) in one folder: the second video had
    overwritten the first under ``a__modified__seed0.mp4``. They are stemmed as the
    report's plots are: ``a`` and ``a_2``."""
    (tmp_path / "sub").mkdir()
    first, second = tmp_path / "a.toml", tmp_path / "sub" / "a.toml"
    first.write_text('extends = "Corridor"\nname = "A"\n')
    second.write_text('extends = "Corridor"\nname = "A"\n[texture]\nseed = 7\n')
    out = tmp_path / "results"
    out.mkdir()
    records = [run_episode(EpisodeSpec(scenario=str(path), filter="modified", particles=20, source="oracle",
                                       max_steps=4))[0] for path in (first, second)]
    (out / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
    paths = [video.video_from_results(out, str(path), "modified", 0, stride=4, width_px=320).path
             for path in (first, second)]
    assert [p.name for p in paths] == ["a__modified__seed0.mp4", "a_2__modified__seed0.mp4"]
    assert all(p.is_file() for p in paths)


def test_an_episode_the_folder_lacks_is_named_with_what_it_holds(tmp_path: Path) -> None:
    rows = [{"scenario": "Office", "filter": f, "seed": s, "status": "ok", "particles": 200, "overrides": ""}
            for f in ("standard", "modified") for s in (0, 1)]
    for args, needle in (
        (("Office", "modifed", 0), "filter='modifed' seed=0; it holds --filter 'modified', 'standard' "
                                   "(did you mean 'modified'?)"),
        (("office", "modified", 0), "; it holds --scenario 'Office' (did you mean 'Office'?)"),
        (("Office", "modified", 5), "seed=5; it holds --seed 0, 1"),
        (("Office", "modified", 0, {"particles": 500}), "particles=500; it holds --particles 200"),
        (("Office", "modified", 0, {"overrides": "crossover=false"}), "; it holds --set (none)"),
    ):
        with pytest.raises(ValueError) as info:
            video.find_record(tmp_path, *args, rows=rows)
        assert str(info.value).endswith(needle), str(info.value)
    assert video.find_record(tmp_path, "Office", "modified", 1, rows=rows) == rows[3]


def test_without_set_or_max_steps_the_plain_episode_is_picked_from_beside_its_variants(tmp_path: Path) -> None:
    """As ``run`` without ``--set`` and ``--max-steps`` runs the plain episode, so a video
    without them picks it; before, it could not be picked once a variant was beside it."""
    def row(overrides: str, max_steps: int | None) -> dict:
        return {"scenario": "Office", "filter": "modified", "seed": 0, "status": "ok", "particles": 200,
                "overrides": overrides, "max_steps": max_steps}

    plain, variant, capped = row("", None), row("crossover=false", None), row("", 50)
    assert video.find_record(tmp_path, "Office", "modified", 0, rows=[variant, plain, capped]) == plain
    assert video.find_record(tmp_path, "Office", "modified", 0, select={"max_steps": 50},
                             rows=[variant, plain, capped]) == capped
    assert video.find_record(tmp_path, "Office", "modified", 0, select={"overrides": "crossover=false"},
                             rows=[variant, plain, capped]) == variant
    # Without the plain episode the choice is still the user's, and the message says how.
    with pytest.raises(ValueError, match=r"2 ok episodes .*overrides .*pick with --set"):
        video.find_record(tmp_path, "Office", "modified", 0, rows=[variant, row("batch_update=false", None)])
    # A step cap every match shares does not tell them apart: the episode without overrides
    # of a folder run with --max-steps is picked without naming the cap again.
    shared = [row("crossover=false", 100), row("", 100)]
    assert video.find_record(tmp_path, "Office", "modified", 0, rows=shared) == shared[1]
    # Its video's name says it has no overrides ("overrides" alone would say the opposite).
    from scenarios.video import _label_stem, _variant_labels

    caption, in_name = _variant_labels(shared, shared[1])
    assert _label_stem(in_name) == "overrides_none"
    assert caption == "overrides="  # as the report's group label


def test_the_plain_episode_beside_a_variant_is_filmed_under_overrides_none(tmp_path: Path) -> None:
    """End to end, from a folder run with one step cap: the episode without overrides is
    picked, replayed and written as ``..._seed0__overrides_none.mp4``; the variant's
    video names its override."""
    records = [run_episode(EpisodeSpec(scenario="Corridor", filter="modified", particles=20, source="oracle",
                                       overrides=overrides, max_steps=4))[0]
               for overrides in ((), (("crossover", False),))]
    out = tmp_path / "results"
    out.mkdir()
    (out / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
    plain = video.video_from_results(out, "Corridor", "modified", 0, stride=4, width_px=320)
    assert plain.path == out / "videos" / "Corridor__modified__seed0__overrides_none.mp4"
    assert plain.path.is_file() and len(_read_back(plain.path)) == plain.frames
    variant = video.video_from_results(out, "Corridor", "modified", 0, select={"overrides": "crossover=false"},
                                       stride=4, width_px=320)
    assert variant.path.name == "Corridor__modified__seed0__overrides_crossover_false.mp4"


def test_a_record_older_than_a_score_field_replays_against_what_it_recorded(tmp_path: Path) -> None:
    """A folder from before the landmark-age scores: its record lacks them and its log
    the arrays they need (the folder reads them as null); the replay scores them, and is
    held only to what the run recorded."""
    from scenarios.episode_log import EpisodeLog

    spec = EpisodeSpec(scenario="Corridor", filter="modified", particles=40, source="oracle", max_steps=12)
    record, log = run_episode(spec)
    out = tmp_path / "results"
    (out / "logs").mkdir(parents=True)
    old_log = EpisodeLog(arrays={k: v for k, v in log.arrays.items() if not k.startswith("aged_")}, meta=log.meta)
    (out / "logs" / "old.npz").write_bytes(old_log.to_bytes())
    old = {k: v for k, v in record.items() if not k.startswith("landmark_error_")} | {"log": "logs/old.npz"}
    (out / "episodes.jsonl").write_text(json.dumps(old) + "\n")
    info = video.video_from_results(out, "Corridor", "modified", 0, stride=6, width_px=640)
    assert info.frames == video.expected_frames(record["steps"], 6)


def test_the_settings_given_beside_a_folder_pick_among_its_episodes(tmp_path: Path) -> None:
    """One episode through two measurement sources in one folder: the video names the
    option that tells them apart, and --measurements (or a --set) picks one."""
    out = tmp_path / "results"
    out.mkdir()
    records = [run_episode(EpisodeSpec(scenario="Corridor", filter="modified", particles=30, source=source,
                                       max_steps=6))[0]
               for source in ("oracle", "oracle:correlation=0.5")]
    (out / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
    with pytest.raises(ValueError, match=r"2 ok episodes .*source .*pick with --measurements"):
        video.video_from_results(out, "Corridor", "modified", 0)
    args = video.video_arguments([str(out), "--scenario", "Corridor", "--seed", "0",
                                  "--measurements", "oracle:correlation=0.50", "--stride", "3", "--width-px", "480"])
    assert video.run_video(args) == 0
    # The setting that tells the episodes apart names the file, so one pick keeps the other's.
    correlated = out / "videos" / "Corridor__modified__seed0__source_oracle_correlation_0.5.mp4"
    assert correlated.is_file()
    umask = os.umask(0o022)
    os.umask(umask)
    assert correlated.stat().st_mode & 0o777 == 0o666 & ~umask  # as the folder's other files, not owner-only
    info = video.video_from_results(out, "Corridor", "modified", 0, select={"source": "oracle"}, stride=3,
                                    width_px=480)
    assert info.path == out / "videos" / "Corridor__modified__seed0__source_oracle.mp4" and correlated.is_file()
    # A replay that does not check writes nothing and leaves the file already there.
    kept = correlated.read_bytes()
    rows = [dict(r, position_rmse_m=123.0) if r["source"] != "oracle" else r for r in records]
    (out / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    with pytest.raises(RuntimeError, match="differs from the recorded episode in position_rmse_m"):
        video.video_from_results(out, "Corridor", "modified", 0, select={"source": "oracle:correlation=0.5"},
                                 stride=3, width_px=480)
    assert correlated.read_bytes() == kept
    assert sorted(p.name for p in (out / "videos").iterdir()) == [
        "Corridor__modified__seed0__source_oracle.mp4", correlated.name]
    with pytest.raises(ValueError, match="no episode for scenario='Corridor' filter='modified' seed=0 "
                                         "overrides='crossover=false'"):
        video.run_video(video.video_arguments([str(out), "--scenario", "Corridor", "--set", "crossover=no"]))
    # Only a .mp4 file is written (a results file named as --out was overwritten).
    notes = out / "notes.json"
    notes.write_text("{}")
    for target in (notes, out / "videos"):
        with pytest.raises(ValueError, match="video file must be a file ending in .mp4"):
            video.video_from_results(out, "Corridor", "modified", 0, out=target, select={"source": "oracle"})
    assert notes.read_text() == "{}"


def test_a_long_variant_label_is_cut_to_a_stem_that_keeps_labels_apart() -> None:
    short = "source=oracle"
    assert video._label_stem(short) == "source_oracle"
    long_a = "particles=21, source=frontend:" + "x" * 300
    long_b = "particles=20, source=frontend:" + "x" * 300
    stem_a, stem_b = video._label_stem(long_a), video._label_stem(long_b)
    assert len(stem_a) == len(stem_b) == 80 and stem_a != stem_b


def test_cli_argument_errors_are_value_errors(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="give a results folder DIR or --out"):
        video.main_video(["--scenario", "Corridor"])
    with pytest.raises(ValueError, match="^video: .*--stride"):
        video.main_video(["--scenario", "Corridor", "--stride", "x"])


@pytest.mark.parametrize("stride", ["0", "-2"])
def test_a_stride_below_one_is_named_not_a_crash(stride: str, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from scenarios.cli import main

    # 0 divided by zero (a traceback); -2 was reported as a negative fps the user never gave.
    status = main(["video", "--scenario", "Corridor", "--max-steps", "2", "--stride", stride,
                   "--out", str(tmp_path / "x.mp4")])
    err = capsys.readouterr().err
    assert status == 2 and err.count("\n") == 1 and "--stride" in err and "fps" not in err
    spec = EpisodeSpec("Corridor", particles=10, max_steps=2)
    with pytest.raises(ValueError, match="stride must be an integer >= 1, got 0"):
        video.write_episode_video(spec, tmp_path / "y.mp4", stride=0)
    assert not (tmp_path / "x.mp4").exists() and not (tmp_path / "y.mp4").exists()


def test_cli_films_an_episode_without_a_results_folder(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from scenarios.cli import main

    out = tmp_path / "film.mp4"
    status = main(["video", "--scenario", "Corridor", "--filter", "standard", "--particles", "30",
                   "--measurements", "oracle", "--max-steps", "6", "--width-px", "640", "--out", str(out)])
    assert status == 0
    height = video_frame.frame_size(640, caption="Corridor / standard / seed 0")[1]
    assert capsys.readouterr().out.strip() == f"{out} (7 frames, 640x{height}, 10 fps)"
    assert len(_read_back(out)) == 7


def test_the_last_step_is_drawn_when_the_stride_does_not_divide(tmp_path: Path,
                                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    drawn = []
    render = video_frame.render_frame

    def keep(view, state, caption, **kwargs):
        drawn.append((state.step, kwargs["ellipse_label"]))
        return render(view, state, caption, **kwargs)

    monkeypatch.setattr(video, "render_frame", keep)
    spec = EpisodeSpec(scenario="Corridor", filter="standard", particles=20, source="oracle", max_steps=7)
    info, record = video.write_episode_video(spec, tmp_path / "v.mp4", stride=3, width_px=640)
    assert record["steps"] == 7
    # Steps 0, 3, 6 by the stride, and 7: the final state the scores describe.
    assert [step for step, _ in drawn] == [0, 3, 6, 7]
    assert info.frames == video.expected_frames(7, 3) == 4 == len(_read_back(info.path))
    assert video.expected_frames(6, 3) == 3 and video.expected_frames(915, 2) == 459
    # The legend says what this filter's ellipses are.
    assert {label for _, label in drawn} == {plots.ellipse_label("standard")}


def test_the_legend_names_every_colour_drawn() -> None:
    entries = dict((label, colour) for label, colour in video_frame.legend_entries(plots.ellipse_label("fastslam2")))
    # Green is also the strip's true-visible-landmark ticks, light green the field-of-view rays.
    assert entries["true visible landmarks (ticks under the strip)"] == video_frame._TRUE
    assert entries["field of view"] == video_frame._FOV
    assert "map means, 2-sigma = EKF covariance + particles' spread" in entries
    assert {video_frame._TRUE, video_frame._FOV, video_frame._EST, video_frame._POSE_PARTICLE, video_frame._LANDMARK_PARTICLE, video_frame._MAP,
            video_frame._BLACK, video_frame._DETECTION} == set(entries.values())
    # Every entry fits the frame: the key wraps onto as many rows as the width needs.
    for width in (960, 640):
        legend = video_frame._draw_legend(width, 40.0, plots.ellipse_label("fastslam2"))
        assert legend.shape == (video_frame.legend_height_px(width), width, 3)
        assert np.all(legend == np.array(video_frame._FOV, np.uint8), axis=-1).sum() >= 100  # its swatch
        layout = video_frame._legend_layout(video_frame.legend_entries(plots.ellipse_label("fastslam2")), width)
        assert video_frame._rows_used(layout) <= video_frame.legend_rows(width)


def test_an_ellipse_larger_than_the_map_panel_is_not_drawn() -> None:
    # A landmark whose depth is still unknown (FastSLAM 2.0: ~1e4 m^2 along the ray)
    # would slash across the whole map: drawn like a landmark with a dot-sized ellipse.
    import dataclasses

    walls = np.array([[0.0, 0.0, 6.0, 0.0], [6.0, 0.0, 6.0, 4.0], [6.0, 4.0, 0.0, 4.0], [0.0, 4.0, 0.0, 0.0]])
    view = video_frame.WorldView.fit(walls, np.array([[1.0, 3.0], [5.0, 3.0]]), video_frame.map_panel_px(640))
    state = _state(np.random.default_rng(3), 4)
    huge = dataclasses.replace(state, map_covs=np.stack([np.eye(2) * 0.02, np.diag([1e4, 1e-4])]))
    tiny = dataclasses.replace(state, map_covs=np.stack([np.eye(2) * 0.02, np.eye(2) * 1e-10]))
    differ = np.any(video_frame._draw_map(view, huge, 1.0) != video_frame._draw_map(view, tiny, 1.0), axis=2).sum()
    assert differ <= 4, differ  # a 200 m outline across the panel would differ in hundreds


def test_the_colour_key_has_room_for_every_filters_key_at_every_width() -> None:
    # Which key needs the most rows depends on where its labels break (630 px: fastslam2's).
    for width in range(320, 1700, 2):
        rows = video_frame.legend_rows(width)
        for name in ("standard", "fastslam2", "mine:make"):
            key = video_frame.legend_entries(plots.ellipse_label(name))
            layout = video_frame._legend_layout(key, width)
            assert video_frame._rows_used(layout) <= rows, (width, name)
            # No label runs past the frame's right edge (wrapped onto more rows instead).
            ends = [x + 14 + video_frame._text_px(line) for _, x, lines in layout for line in lines]
            assert max(ends) <= width, (width, name)


def test_a_key_label_wider_than_a_narrow_frame_wraps_instead_of_running_off_its_edge() -> None:
    # At 320 px "map means, 2-sigma = EKF covariance + particles' spread" is ~380 px wide:
    # cv2.putText drew it past the frame's edge, cut off after "parti".
    for name in ("standard", "fastslam2", "mine:make"):
        label = plots.ellipse_label(name)
        legend = video_frame._draw_legend(320, 40.0, label)
        assert legend.shape == (video_frame.legend_height_px(320), 320, 3)
        assert np.all(legend[:, -4:] == 255)  # nothing drawn at the right edge
        (lines,) = [lines for _, _, lines in video_frame._legend_layout(video_frame.legend_entries(label), 320)
                    if lines[0].startswith("map means")]
        assert len(lines) == 2 and " ".join(lines) == video_frame.legend_entries(label)[6][0]


def test_the_header_wraps_in_a_narrow_frame_and_every_frame_of_a_video_is_one_size() -> None:
    # At 320-640 px the one-line header ("Office / modified / seed 0   step 915   t = 91.5 s
    # ...", ~720 px) ran past the frame's right edge: at 400 px it was cut off after the time.
    import dataclasses

    captions = ("Office / modified / seed 0", "SymmetricRoom-images-x8 / fastslam2 / seed 12",
                "SymmetricRoom-images-x8 / modified [particles=100, overrides=resample_threshold=0.5] / seed 3")
    for width in (320, 360, 400, 640, 960):
        for caption in captions:
            size = video_frame.frame_size(width, caption=caption)
            assert size[0] == width and size[1] % 2 == 0  # mp4v wants even sides
            view = video_frame.WorldView.fit(_WALLS, np.array([[1.0, 3.0], [5.0, 3.0]]),
                                       video_frame.map_panel_px(width, caption=caption))
            header_px = video_frame.header_height_px(width, caption=caption)
            rows = {}
            # The first frame, a typical one and one with the widest fields (a 28 800-step
            # episode, thousands of map landmarks): the header's lines break at the same places.
            for step, ess, mapped in ((0, float("nan"), 0), (915, 0.5, 12), (28_800, 1.0, 2_500)):
                state = dataclasses.replace(_state(np.random.default_rng(3), 4), step=step, time_s=0.1 * step,
                                            ess_ratio=ess, map_means=np.full((mapped, 2), 3.0),
                                            map_covs=np.tile(np.eye(2) * 0.02, (mapped, 1, 1)))
                frame = video_frame.render_frame(view, state, caption, width_px=width, hfov_rad=1.0)
                assert (frame.shape[1], frame.shape[0]) == size, (width, caption, step)
                # Nothing drawn in the header's right margin: every line ends inside the frame.
                assert np.all(frame[:header_px, -6:] == 255), (width, caption, step)
                lines = video_frame.header_lines(caption, video_frame.header_fields(state), width)
                assert all(8 + video_frame._header_px(line) <= width - 8 for line in lines), (width, caption, lines)
                # All of it is there, in its order.
                whole = "   ".join([caption, *video_frame.header_fields(state)])
                assert " ".join(lines).replace(" / ", " ").split() == whole.replace(" / ", " ").split()
                rows[step] = [len(line.split("   ")) for line in lines]
            assert len(set(map(tuple, rows.values()))) == 1, rows  # the same layout in every frame
            assert header_px == video_frame.HEADER_PX + video_frame.HEADER_LINE_PX * (len(lines) - 1)
    # Where it fits, the header is the one line it was (960 px: the stored quickstart's frames).
    state = _state(np.random.default_rng(3), 4)
    assert video_frame.header_lines(captions[0], video_frame.header_fields(state), 960) == (
        "Office / modified / seed 0   step 4   t = 0.4 s   ESS/N 0.50   diversity n/a   landmarks 2",)
    assert video_frame.frame_size(960, caption=captions[0]) == video_frame.frame_size(960)
    # At 320 px the caption and the fields each have lines of their own.
    assert video_frame.header_lines(captions[1], video_frame.header_fields(state), 320) == (
        "SymmetricRoom-images-x8 / fastslam2", "seed 12", "step 4   t = 0.4 s", "ESS/N 0.50   diversity n/a",
        "landmarks 2")


def test_a_caption_word_wider_than_the_frame_is_drawn_smaller() -> None:
    # A scenario file's stem wider than a 320 px frame cannot be broken at a space: its line
    # shrinks instead of running off the edge.
    caption = "a-scenario-file-with-a-remarkably-long-name-v2 / modified / seed 0"
    view = video_frame.WorldView.fit(_WALLS, np.array([[1.0, 3.0], [5.0, 3.0]]), video_frame.map_panel_px(320, caption=caption))
    state = _state(np.random.default_rng(3), 4)
    lines = video_frame.header_lines(caption, video_frame.header_fields(state), 320)
    assert lines[:2] == ("a-scenario-file-with-a-remarkably-long-name-v2", "modified / seed 0")
    assert video_frame._header_px(lines[0]) > 320 - 16
    frame = video_frame.render_frame(view, state, caption, width_px=320, hfov_rad=1.0)
    header = frame[:video_frame.header_height_px(320, caption=caption)]
    assert np.all(header[:, -6:] == 255)
    assert np.any(header[:video_frame.HEADER_PX, 8:20] < 128) and np.any(header[:video_frame.HEADER_PX, 290:312] < 128)


def test_a_scenario_file_edited_since_the_run_is_refused_before_the_replay(tmp_path: Path) -> None:
    """The folder keeps the digest of each scenario file its episodes ran; an edited file
    is refused at once, naming it, rather than replayed in full to differ in its scores."""
    from scenarios.batch import run_batch

    mine = tmp_path / "mine.toml"
    mine.write_text('extends = "Corridor"\nname = "Mine"\n')
    out = tmp_path / "results"
    run_batch([EpisodeSpec(str(mine), filter="modified", particles=30, max_steps=6)], out, jobs=1, progress=False)
    mine.write_text('extends = "Corridor"\nname = "Mine, renamed"\n')  # the same world: filmed
    assert video.video_from_results(out, str(mine), "modified", 0, stride=6, width_px=480).frames >= 1
    mine.write_text('extends = "Corridor"\nname = "Mine"\n[noise]\npixel_std = 16.0\n')
    with pytest.raises(ValueError, match=rf"^scenario file {re.escape(str(mine))} changed since its episodes in "
                                         r"\S+ ran .*: a replay would run another world; restore the file$"):
        video.video_from_results(out, str(mine), "modified", 0, out=tmp_path / "edited.mp4")
    assert not (tmp_path / "edited.mp4").exists()


def test_verify_video_refuses_a_file_of_another_frame_size(tmp_path: Path) -> None:
    """A video whose frames read back at another size than expected is refused, naming the
    file and both sizes (the count alone matching is not enough)."""
    from scenarios.video_file import verify_video, write_video

    path = tmp_path / "v.mp4"
    info = write_video([np.zeros((48, 64, 3), np.uint8)] * 3, path, fps=10.0)
    assert (info.frames, info.width_px, info.height_px) == (3, 64, 48)
    assert verify_video(path, 3, (64, 48)).frames == 3
    with pytest.raises(RuntimeError, match=r"v\.mp4 reads back as 3 frames of 64x48, expected 3 of 80x48"):
        verify_video(path, 3, (80, 48))
    with pytest.raises(RuntimeError, match=r"expected 3 of 64x60"):
        verify_video(path, 3, (64, 60))


def _video_row(overrides: str, max_steps: int | None, particles: int = 200, source: str = "frontend") -> dict:
    return {"scenario": "Office", "filter": "modified", "seed": 0, "status": "ok", "particles": particles,
            "source": source, "overrides": overrides, "max_steps": max_steps}


def test_a_step_cap_given_alone_still_picks_the_episode_without_overrides(tmp_path: Path) -> None:
    # "--max-steps 50" without --set: as `run` with that cap and no --set, the episode at
    # that cap without overrides, beside a variant at the same cap; only the settings not
    # given are taken as the plain run's.
    capped, variant = _video_row("", 50), _video_row("crossover=false", 50)
    rows = [variant, capped, _video_row("", None)]
    assert video.find_record(tmp_path, "Office", "modified", 0, select={"max_steps": 50}, rows=rows) == capped


def test_two_plain_episodes_are_not_picked_between_silently(tmp_path: Path) -> None:
    # The plain episode is picked only when it is the only one: two without overrides and
    # step cap (here at two particle counts) are the user's to choose, and the message says how.
    rows = [_video_row("", None, particles=200), _video_row("", None, particles=500), _video_row("crossover=false", None)]
    with pytest.raises(ValueError, match=r"3 ok episodes .*particles \['200', '500'\]: pick with --particles"):
        video.find_record(tmp_path, "Office", "modified", 0, rows=rows)
