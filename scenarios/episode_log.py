"""The per-episode log: everything needed to rescore, plot or audit one episode.

An ``EpisodeLog`` is a flat mapping of named numpy arrays plus a JSON-serialisable
``meta`` dict, saved as one compressed ``.npz`` (``meta`` stored as a JSON string under
the key ``meta_json``). Every pose, landmark and covariance is in the scenario's **world
frame**: the filter estimates in its own frame (origin and heading at the robot's true
start pose ``start_pose``), and the runner maps its estimates out of that frame with the
known start pose. Errors, distances and NEES are invariant under that rigid transform,
so scores are the same in either frame. Metres and radians.

Time-indexed arrays have ``T = steps + 1`` rows: row 0 is the reset frame (the filter
updates on the first strip before any motion), row ``t`` follows env step ``t``.

Dtypes: ids, steps, rows, counts and ``ancestry_depth`` are int64; ``particle_pose`` and
``particle_landmarks`` float32; everything else float64.

Arrays (``M`` estimated landmarks, ``L`` true landmarks, ``D`` detections over the run,
``C``/``X`` landmarks created/deleted over the run, ``G`` landmark-age estimates, ``N`` particles):

===========================  =============  ==============================================
key                          shape          meaning
===========================  =============  ==============================================
``true_pose``                (T, 3)         true ``[x, y, phi]``
``est_pose``                 (T, 3)         the filter's pose mean
``est_pose_cov``             (T, 3, 3)      the filter's pose covariance
``diag_<name>``              (T,)           each filter diagnostic (``ess_ratio``, ...)
``t_env_ms``                 (T,)           wall time of ``env.step`` (0 at row 0)
``t_frontend_ms``            (T,)           wall time of the measurement source
``t_filter_ms``              (T,)           wall time of ``predict`` + ``update``
``n_detections``             (T,)           detections per frame
``ancestry_depth``           (T,)           updates back to the particles' latest common
                                            ancestor (``filter.genealogy``)
``start_pose``               (3,)           true start pose: the filter frame's origin
``dt_s``                     ()             env step length, seconds
``walls``                    (W, 4)         wall segments ``[x0, y0, x1, y1]``
``true_landmark_ids``        (L,)           env landmark ids
``true_landmark_positions``  (L, 2)         true landmark positions
``seen_true_ids``            (S,)           true ids visible in at least one frame
``map_ids``                  (M,)           final estimated landmark ids
``map_means``                (M, 2)         final landmark means
``map_covs``                 (M, 2, 2)      final landmark covariances
``particle_pose``            (N, 3)         final particle poses
``particle_landmarks``       (N, M, 2)      final particle landmarks, ``map_ids`` order
``particle_weights``         (N,)           final normalised weights
``det_step``                 (D,)           row of each detection
``det_true_id``              (D,)           true id behind it (-1: spurious;
                                            ``scenarios.sources``)
``det_association``          (D,)           filter's association (id >= 0 or a code)
``det_quality``              (D,)           quality ``Q`` the filter used
``created_step``, ``_id``    (C,)           landmarks created, by row
``deleted_step``, ``_id``    (X,)           landmarks deleted, by row
``aged_id``                  (G,)           a landmark alive ``aged_steps`` after its
                                            creation (``scoring.LANDMARK_AGES_S``)
``aged_steps``               (G,)           that age, in steps
``aged_xy``                  (G, 2)         its mean estimate at that age
``pair_ranges_m``            (2,)           near and far pseudo-ranges of a new near/far
                                            pair (filters that make pairs only)
===========================  =============  ==============================================
"""

from __future__ import annotations

import io
import json
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np


def create_beside(path: Path, suffix: str) -> tuple[int, Path]:
    """Create a new hidden file beside ``path`` (``.<name>.<random hex><suffix>``, the name
    cut to 100 characters) to be moved onto it once written; returns its descriptor, open
    for writing, and its path.

    It is created as ``open()`` would create it, so the umask decides who may read the
    result (``mkstemp``'s files are owner-only, and ``os.replace`` keeps that).
    """
    tmp = path.parent / f".{path.name[:100]}.{os.urandom(6).hex()}{suffix}"
    return os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0), 0o666), tmp


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temporary file in the same folder + ``os.replace``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = create_beside(path, ".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def log_is_whole(path: str | Path) -> bool:
    """Whether ``path`` holds an episode log as far as its ``.npz`` (zip) directory tells:
    the file is there, its directory is whole and lists ``meta_json``. A deleted log, one
    cut short (a partial copy, a full disk) or another file fails; the arrays themselves
    are not read (a resume checks every log of its folder, and would decompress them all)."""
    try:
        with zipfile.ZipFile(path) as archive:
            return "meta_json.npy" in archive.namelist()
    except (OSError, zipfile.BadZipFile):
        return False


class MissingArrayError(KeyError, ValueError):
    """An episode log lacks an array that was asked for: a ``KeyError`` (a lookup by name
    failed) and a ``ValueError`` (the log is not one the runner writes), so that what
    refuses an unreadable log refuses this one too."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""  # the message as written (KeyError's str quotes it)


@dataclass(frozen=True)
class EpisodeLog:
    """Named arrays of one episode (see the module docstring) and its metadata."""

    arrays: dict[str, np.ndarray]
    meta: dict[str, Any] = field(default_factory=dict)

    def __getitem__(self, key: str) -> np.ndarray:
        try:
            return self.arrays[key]
        except KeyError:
            raise MissingArrayError(f"episode log has no array {key!r} (a log written by an older version of "
                                    "the runner, or not by the runner, may lack it)") from None

    def __contains__(self, key: object) -> bool:
        return key in self.arrays

    def diagnostics(self) -> dict[str, np.ndarray]:
        """The filter diagnostics, keyed without the ``diag_`` prefix."""
        return {k[5:]: v for k, v in self.arrays.items() if k.startswith("diag_")}

    def to_bytes(self) -> bytes:
        """The compressed ``.npz`` image of this log."""
        buf = io.BytesIO()
        np.savez_compressed(buf, meta_json=np.array(json.dumps(self.meta, sort_keys=True)), **self.arrays)
        return buf.getvalue()

    def save(self, path: str | Path) -> Path:
        """Write atomically to ``path`` (a temporary file, then ``os.replace``)."""
        path = Path(path)
        atomic_write_bytes(path, self.to_bytes())
        return path

    @classmethod
    def from_bytes(cls, data: bytes, name: str = "<bytes>") -> "EpisodeLog":
        """The log of an ``.npz`` image (``to_bytes``); ``ValueError`` naming ``name`` if unreadable."""
        return cls._from_npz(io.BytesIO(data), name)

    @classmethod
    def load(cls, path: str | Path) -> "EpisodeLog":
        """The log saved at ``path``; ``ValueError`` naming it if missing or unreadable."""
        path = Path(path)
        if not path.is_file():
            raise ValueError(f"episode log {path} does not exist")
        with open(path, "rb") as fh:
            return cls._from_npz(io.BytesIO(fh.read()), str(path))

    @classmethod
    def _from_npz(cls, fh: io.BytesIO, name: str) -> "EpisodeLog":
        # An .npz is a zip archive; np.load takes anything else for a pickle, and its
        # message would suggest loading the file unsafely.
        if not fh.getvalue().startswith(b"PK"):
            raise ValueError(f"episode log {name} is not a readable .npz: not a zip archive")
        try:
            with np.load(fh, allow_pickle=False) as npz:
                arrays = {k: npz[k] for k in npz.files}
        except Exception as exc:  # a truncated or damaged archive: say which
            raise ValueError(f"episode log {name} is not a readable .npz: {exc}") from None
        if "meta_json" not in arrays:
            raise ValueError(f"episode log {name} lacks meta_json")
        try:
            meta = json.loads(str(arrays.pop("meta_json")))
        except ValueError as exc:
            raise ValueError(f"episode log {name}: meta_json is not valid JSON ({exc})") from None
        if not isinstance(meta, dict):
            raise ValueError(f"episode log {name}: meta_json must be a JSON object, got {type(meta).__name__}")
        return cls(arrays=arrays, meta=meta)
