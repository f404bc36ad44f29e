"""Mutation round 9: results pooling, the result store, intervals, episode keys, state growth."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from scenarios.result_store import SCENARIO_FILES_JSON
from scenarios.results import find_episode_log, pooled_episodes
from tests.test_report import _record


def _folder(path: Path, rows: list[dict], digests: dict[str, str] | None = None) -> Path:
    path.mkdir(parents=True)
    (path / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    if digests is not None:
        (path / SCENARIO_FILES_JSON).write_text(json.dumps(digests))
    return path


# --- scenarios/results.py: pooling several folders


def test_one_world_in_three_folders_is_named_as_the_first_folder_names_it(tmp_path: Path) -> None:
    """The second folder's name of a world must not become the name the third folder's
    episodes of it are renamed to: all three are the first folder's scenario."""
    names = ("toml/a.toml", "/elsewhere/toml/a.toml", "/third/toml/a.toml")
    folders = [_folder(tmp_path / f"f{k}", [_record(name, filt, 0, 1.0, None)], {name: "d" * 16})
               for k, (name, filt) in enumerate(zip(names, ("standard", "modified", "fastslam2")))]
    assert [r["scenario"] for r in pooled_episodes(folders)] == [names[0]] * 3


def test_a_later_folders_log_is_found_from_the_first_folder(tmp_path: Path) -> None:
    """A record of a folder after the first names its log by absolute path, so a log that
    only that folder holds is found (the plots read logs from the first folder)."""
    first = _folder(tmp_path / "first", [_record("A", "standard", 0, 1.0, None)])
    other = _folder(tmp_path / "other", [_record("A", "modified", 0, 1.0, "logs/only-here.npz"),
                                        _record("A", "modified", 1, 1.0, "bare.npz")])
    (other / "logs").mkdir()
    for name in ("only-here.npz", "bare.npz"):
        (other / "logs" / name).write_bytes(b"x")
    rows = {r["seed"]: r for r in pooled_episodes([first, other]) if r["filter"] == "modified"}
    assert Path(rows[0]["log"]).is_absolute()
    assert find_episode_log(first, rows[0]) == (other / "logs" / "only-here.npz").resolve()
    # A bare file name inside the other folder's logs/ is found there too.
    assert find_episode_log(first, rows[1]) == (other / "logs" / "bare.npz").resolve()


def test_an_empty_collapse_step_in_a_record_is_read_as_no_collapse(tmp_path: Path) -> None:
    """``collapse_step`` may be recorded empty (as the CSV spells "no collapse"): the
    record loads, and the report counts it as no collapse."""
    from scenarios.report import summarise
    from scenarios.results import load_episodes

    rows = [_record("A", "f", seed, 1.0, None) for seed in range(3)]
    rows[0]["collapse_step"], rows[1]["collapse_step"] = "", 7
    folder = _folder(tmp_path / "r", rows)
    (group,) = summarise(load_episodes(folder))
    assert group.n_collapsed == 1 and group.scores["collapse_step"].n == 1


# --- scenarios/result_store.py


def test_an_appended_record_is_fsynced_with_its_line_in_the_file(tmp_path: Path, monkeypatch) -> None:
    """``append_jsonl``: "once this returns it survives a kill": the file is fsync-ed
    after its line is written, and the line is whole."""
    import os

    from scenarios import result_store

    path = tmp_path / "episodes.jsonl"
    path.write_text('{"a": 1}\n')
    synced: list[tuple[int, int]] = []
    real_fsync = os.fsync

    def fsync(fd: int) -> None:
        st = os.fstat(fd)
        synced.append((st.st_ino, st.st_size))
        real_fsync(fd)

    monkeypatch.setattr(result_store.os, "fsync", fsync)
    result_store.append_jsonl(path, {"b": 2})
    assert path.read_text() == '{"a": 1}\n{"b": 2}\n'
    assert (path.stat().st_ino, path.stat().st_size) in synced


def test_a_folder_holding_one_world_under_two_names_resumes_either_name(tmp_path: Path) -> None:
    """A folder written before the resume refused two names of one world (here ``Office``
    and its file) holds episodes of both: resuming either name continues its own
    episodes, and is not refused as "the world of" the other."""
    from scenarios.result_store import ResultStore, check_scenario_files
    from scenarios.runner import EpisodeSpec
    from scenarios.schema import BUILTIN_DIR, scenario_file_digest

    office_file = str(BUILTIN_DIR / "Office.toml")
    out = _folder(tmp_path / "old", [_record("Office", "standard", 0, 1.0, None),
                                     _record(office_file, "standard", 0, 1.0, None)],
                  {office_file: scenario_file_digest(office_file)})
    store = ResultStore(out)
    check_scenario_files(store, [EpisodeSpec("Office", seed_index=1)])
    check_scenario_files(store, [EpisodeSpec(office_file, seed_index=1)])
    # A third name of that world, of which the folder holds no episodes, is still refused.
    copy = tmp_path / "copy.toml"
    copy.write_text(Path(office_file).read_text())
    with pytest.raises(ValueError, match="is the world of"):
        check_scenario_files(store, [EpisodeSpec(str(copy))])


# --- scenarios/intervals.py


def test_mean_ci_leaves_out_infinite_values() -> None:
    """"Null, NaN and inf values are left out": an inf score (a diverged episode's
    RMSE, say) would make the mean and the interval inf."""
    from scenarios.intervals import finite_values, mean_ci

    ci = mean_ci([1.0, float("inf"), 3.0, float("-inf"), None])
    assert ci.n == 2 and ci.mean == pytest.approx(2.0)
    assert ci.ci_half_width == pytest.approx(mean_ci([1.0, 3.0]).ci_half_width)
    np.testing.assert_array_equal(finite_values(["", "inf", 2, "nan"]), [2.0])


def test_a_scenario_file_the_folder_keeps_no_digest_of_passes_the_unchanged_check(tmp_path: Path) -> None:
    """``check_scenario_file_unchanged`` (the video's replay check): a file the folder
    keeps no digest of (a folder written before the digests were kept) passes; one whose
    kept digest differs from the file's is refused."""
    from scenarios.result_store import check_scenario_file_unchanged
    from scenarios.schema import BUILTIN_DIR, scenario_file_digest

    mine = tmp_path / "mine.toml"
    mine.write_text((BUILTIN_DIR / "Office.toml").read_text())
    out = _folder(tmp_path / "out", [_record(str(mine), "standard", 0, 1.0, None)])
    check_scenario_file_unchanged(str(mine), out)  # no scenario_files.json at all
    (out / SCENARIO_FILES_JSON).write_text(json.dumps({"other.toml": "e" * 16}))
    check_scenario_file_unchanged(str(mine), out)  # digests of other files only
    (out / SCENARIO_FILES_JSON).write_text(json.dumps({str(mine): scenario_file_digest(mine)}))
    check_scenario_file_unchanged(str(mine), out)
    (out / SCENARIO_FILES_JSON).write_text(json.dumps({str(mine): "e" * 16}))
    with pytest.raises(ValueError, match="changed since its episodes"):
        check_scenario_file_unchanged(str(mine), out)


# --- filter/ekf_landmarks.py


def test_an_unknown_depth_landmark_is_placed_and_spread_as_one_at_the_clamped_depth() -> None:
    """``inverse_depth_to_point``: ``rho`` below ``min_rho`` (a depth still unknown, or
    "beyond infinity") is clamped; the point *and* the covariance's Jacobian are taken at
    the clamped ``rho``, so the covariance stays finite and huge along the ray instead of
    blowing up (rho = 0) or flipping behind the anchor (rho < 0)."""
    from filter.ekf_landmarks import inverse_depth_to_point

    anchor = np.array([[1.0, 2.0]] * 3)
    landmarks = np.array([[0.3, 0.0], [0.3, -0.05], [0.3, 0.02]])  # the last at min_rho
    cov = np.tile(np.diag([1e-4, 1e-4]), (3, 1, 1))
    point, pcov = inverse_depth_to_point(anchor, landmarks, cov, min_rho=0.02)
    assert np.all(np.isfinite(pcov))
    np.testing.assert_allclose(point[:2], point[[2, 2]])
    np.testing.assert_allclose(pcov[:2], pcov[[2, 2]])
    # Along the ray (theta = 0.3) the spread is rho's: sigma_rho / rho^2 = 0.01 / 4e-4 = 25 m.
    ray = np.array([np.cos(0.3), np.sin(0.3)])
    assert ray @ pcov[2] @ ray == pytest.approx(25.0**2, rel=1e-9)


# --- filter/references.py


@pytest.mark.parametrize("name, ok", [
    ("my_filters:wide", True), ("lab.resamplers:keep_best", True),
    ("my_filters:wide extra", False), ("my_filters:wide()", False), ("mod:fn:more", False),
    ("mod:fn.attr", False), (" mod:fn", False), ("mod:", False), (":fn", False), ("1mod:fn", False),
])
def test_a_reference_is_exactly_module_colon_function(name: str, ok: bool) -> None:
    """``is_reference``: the whole string is ``module:function``, not a string that starts
    with one: ``import_callable`` refuses ``my_filters:wide extra`` as no reference
    rather than importing ``my_filters``."""
    from filter.references import import_callable, is_reference

    assert is_reference(name) is ok
    if not ok:
        with pytest.raises(ValueError, match="is not a module:function reference"):
            import_callable(name, "filter")


def test_a_module_imported_from_a_zip_has_no_source_file_to_digest(tmp_path: Path, monkeypatch) -> None:
    """``module_file`` is None for a module whose ``__file__`` is no file (imported from a
    zip archive): ``factory_file_digest`` then keeps no digest rather than failing to
    read a path inside the archive."""
    import sys
    import zipfile

    from filter.references import import_callable, module_file
    from scenarios.result_store import factory_file_digest

    archive = tmp_path / "lab.zip"
    with zipfile.ZipFile(archive, "w") as zf:
        zf.writestr("zipped_rules9_filters.py", "def wide(**kwargs):\n    return None\n")
    monkeypatch.syspath_prepend(str(archive))
    monkeypatch.delitem(sys.modules, "zipped_rules9_filters", raising=False)
    try:
        assert callable(import_callable("zipped_rules9_filters:wide", "filter"))
        assert module_file("zipped_rules9_filters:wide") is None
        assert factory_file_digest("zipped_rules9_filters:wide") is None
        # A module of a plain file has it.
        (tmp_path / "plain_rules9_filters.py").write_text("def wide(**kwargs):\n    return None\n")
        monkeypatch.syspath_prepend(str(tmp_path))
        import_callable("plain_rules9_filters:wide", "filter")
        assert module_file("plain_rules9_filters:wide") == str(tmp_path / "plain_rules9_filters.py")
    finally:
        sys.modules.pop("zipped_rules9_filters", None)
        sys.modules.pop("plain_rules9_filters", None)


# --- scenarios/wall_geometry.py


DIAMOND = np.array([[0.0, -2.0, 2.0, 0.0], [2.0, 0.0, 0.0, 2.0], [0.0, 2.0, -2.0, 0.0], [-2.0, 0.0, 0.0, -2.0]])


def test_a_room_of_diagonal_walls_is_closed() -> None:
    """Diagonal walls are drawn as 8-connected cell lines, which part only 4-connected
    free regions: a room turned 45 degrees encloses its inside like any other room."""
    from scenarios.wall_geometry import free_space_unbounded, robot_can_reach, same_free_region

    inside, also_inside, outside = np.array([0.0, 0.0]), np.array([0.5, 0.7]), np.array([1.8, 1.8])
    assert not free_space_unbounded(inside, DIAMOND)
    assert free_space_unbounded(outside, DIAMOND)
    assert same_free_region(inside, also_inside, DIAMOND)
    assert not same_free_region(inside, outside, DIAMOND)
    assert not robot_can_reach(inside, outside, DIAMOND, 0.1)
    assert robot_can_reach(inside, also_inside, DIAMOND, 0.1)


def test_robot_can_reach_answers_true_for_a_point_without_the_clearance() -> None:
    """``robot_can_reach`` leaves a point too close to a wall to the callers (which refuse
    it first, naming the wall): True, not "no path"."""
    from scenarios.wall_geometry import robot_can_reach

    room = np.array([[0.0, 0.0, 4.0, 0.0], [4.0, 0.0, 4.0, 4.0], [4.0, 4.0, 0.0, 4.0], [0.0, 4.0, 0.0, 0.0]])
    assert robot_can_reach(np.array([1.0, 1.0]), np.array([3.0, 3.0]), room, 0.2)
    assert robot_can_reach(np.array([0.05, 2.0]), np.array([3.0, 3.0]), room, 0.2)  # 5 cm from a wall
    assert robot_can_reach(np.array([3.0, 3.0]), np.array([2.0, 3.97]), room, 0.2)


# --- scenarios/video_file.py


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
