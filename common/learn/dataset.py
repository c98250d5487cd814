"""Labelled window datasets: what 02_label.py writes and 03_train.py reads.

One file per task, `DIR/datasets/<task>.npz`, no pickle (meta is a JSON string). It keeps the raw
follower states of every kept demo once, concatenated, and describes each action sequence
A_t = [s_t .. s_{t+W-1}] (Section "Policy Learning") by the row of its first state, so windows are
cut on demand instead of being stored W times over.

Keys of the .npz:
    schema_version  ()       int64   SCHEMA_VERSION
    task            ()       str
    states          (N, 24)  float32 raw [q1..q8, dq1..dq8, tau1..tau8] of all kept episodes
    row_episode     (N,)     int64   episode id of each row (rows of one episode are contiguous)
    starts          (M,)     int64   row of each window's first state
    episode         (M,)     int64   episode id (NNNN of episode_NNNN.npz) of each window
    labels          (M, 2)   float32 weak labels y_s in {0, .5, 1}, columns = label_names
    is_train        (M,)     bool    split by episode
    mean, std       (24,)    float32 per-dim statistics of the training episodes' rows
    label_names     (2,)     str     = paper.DIRECTIVES[task]
    window, stride  ()       int64
    meta_json       ()       str     config, seed, profile, source paths, schema_version
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from common import paper
from common.io import StageError, write_npz

SCHEMA_VERSION = 1
# Validation windows per pass and behind latents.json (03_train.py --val-windows; an evenly spaced
# subset of the validation episodes' windows). 05_tables.py's orientation threshold reads it.
VAL_WINDOWS = 1024
# Per-dimension floor of the normalisation std, by quantity: q (rad), dq (rad/s), tau (N m).
# Choice: a dimension that barely moves in the demos (the twist joints 3, 5, 7 in pick-and-place
# have std ~0.005 rad, 0.007 rad/s, 0.005 N m) would otherwise be scaled up to unit variance, so
# its sensor-level noise dominates L_rec and the model fits that noise: on the first cpu run the
# pick-and-place ACT's validation L_rec was 0.96 against 0.17 on training windows, 10.0 of it in
# dq3 alone. The floors are the scale below which these signals carry no task information
# (0.02 rad is 6 mm at the hand).
STD_FLOOR = np.array([0.02] * paper.N_JOINTS + [0.05] * paper.N_JOINTS + [0.05] * paper.N_JOINTS,
                     dtype=np.float32)

_KEYS = ("schema_version", "task", "states", "row_episode", "starts", "episode", "labels",
         "is_train", "mean", "std", "label_names", "window", "stride", "meta_json")


@dataclass
class WindowDataset:
    """Sliding-window action sequences of one task with their weak labels and split."""

    task: str
    states: np.ndarray  # (N, 24) float32 raw follower states of all kept episodes, concatenated
    starts: np.ndarray  # (M,) int64 row in `states` of each window's first state
    episode: np.ndarray  # (M,) int64 episode id of each window
    labels: np.ndarray  # (M, 2) float32 weak labels, columns in paper.DIRECTIVES[task] order
    is_train: np.ndarray  # (M,) bool, split by episode
    mean: np.ndarray  # (24,) float32, from training episodes only
    std: np.ndarray  # (24,) float32, from training episodes only (floored at STD_FLOOR)
    label_names: tuple[str, ...]
    window: int  # W = paper.WINDOW
    stride: int
    meta: dict = field(default_factory=dict)  # config + seed + profile + sources; schema_version
    row_episode: np.ndarray | None = None  # (N,) int64 episode id of each row of `states`

    def normalize(self, s: np.ndarray) -> np.ndarray:
        """(..., 24) raw -> (..., 24) normalised float32."""
        return ((np.asarray(s, dtype=np.float32) - self.mean) / self.std).astype(np.float32)

    def denormalize(self, s: np.ndarray) -> np.ndarray:
        """(..., 24) normalised -> (..., 24) raw float32."""
        return (np.asarray(s, dtype=np.float32) * self.std + self.mean).astype(np.float32)

    def windows(self, idx: np.ndarray) -> np.ndarray:
        """Action sequences A_t of windows `idx`: (len(idx), W, 24) normalised float32."""
        idx = np.asarray(idx, dtype=np.int64).reshape(-1)
        rows = self.starts[idx][:, None] + np.arange(self.window)[None, :]  # (B, W)
        return self.normalize(self.states[rows])

    def split(self, train: bool) -> np.ndarray:
        """Window indices (int64) of the training (train=True) or validation split."""
        return np.flatnonzero(self.is_train == bool(train)).astype(np.int64)

    def __len__(self) -> int:
        return int(self.starts.shape[0])


def target_rows(ds: WindowDataset, target: str = paper.TARGET) -> np.ndarray:
    """(N, 24) raw rows beside ds.states of what the decoder predicts (paper.TARGETS): the follower
    states themselves, or the demos' leader states as the follower's command [q_l, dq_l, -tau_l]
    (bilateral.leader_as_command), read from the episode files the dataset was built from (its
    meta "sources", episode_NNNN.npz), each checked to hold the dataset's follower rows."""
    if target not in paper.TARGETS:
        raise StageError(f"target {target!r}; valid: {', '.join(paper.TARGETS)}")
    if target == "follower":
        return ds.states
    from common.sim.bilateral import leader_as_command  # the sim stack only where it is needed
    from common.sim.demos import EPISODE_RE

    out = np.full_like(ds.states, np.nan)
    for src in ds.meta.get("sources", []):
        path = Path(src)
        if not path.exists():
            raise StageError(f"{path}: missing, and --target leader reads the demos' leader states "
                             f"from the episode files the dataset was built from")
        name = EPISODE_RE.match(path.name)
        if name is None:
            raise StageError(f"{path}: not an episode_NNNN.npz file (the dataset's meta sources)")
        rows = ds.row_episode == int(name.group(1))
        with np.load(path, allow_pickle=False) as d:
            if "leader_state" not in d.files:
                raise StageError(f"{path}: no leader_state (collected without the leader)")
            follower, leader = d["state"].astype(np.float32), d["leader_state"].astype(np.float32)
        if not rows.any():
            continue  # an episode 02_label did not keep
        if follower.shape != ds.states[rows].shape or not np.array_equal(follower, ds.states[rows]):
            raise StageError(f"{path}: its follower states differ from the dataset's rows of that "
                             f"episode (demos re-collected after 02_label.py? re-run it)")
        out[rows] = leader_as_command(leader)
    if np.isnan(out).any():
        raise StageError(f"{dataset_path('.', ds.task)}: rows without a source episode's leader "
                         f"states (meta sources incomplete; re-run 02_label.py)")
    return out


def dataset_path(run_dir: Path, task: str) -> Path:
    return Path(run_dir) / "datasets" / f"{task}.npz"


def save_dataset(path: Path, ds: WindowDataset) -> None:
    """Validate and write `ds` atomically as one .npz (no pickle)."""
    if ds.row_episode is None:
        raise StageError(f"{path}: dataset has no row_episode (episode id per state row)")
    meta = dict(ds.meta)
    meta["schema_version"] = SCHEMA_VERSION
    arrays = dict(
        schema_version=np.int64(SCHEMA_VERSION),
        task=np.str_(ds.task),
        states=np.asarray(ds.states, dtype=np.float32),
        row_episode=np.asarray(ds.row_episode, dtype=np.int64),
        starts=np.asarray(ds.starts, dtype=np.int64),
        episode=np.asarray(ds.episode, dtype=np.int64),
        labels=np.asarray(ds.labels, dtype=np.float32),
        is_train=np.asarray(ds.is_train, dtype=bool),
        mean=np.asarray(ds.mean, dtype=np.float32),
        std=np.asarray(ds.std, dtype=np.float32),
        label_names=np.array(list(ds.label_names), dtype=np.str_),
        window=np.int64(ds.window),
        stride=np.int64(ds.stride),
        meta_json=np.str_(json.dumps(meta, sort_keys=True, default=str)),
    )
    _validate(path, arrays)
    write_npz(path, **arrays)


def load_dataset(path: Path) -> WindowDataset:
    """Read and validate a dataset file; any problem is a one-line StageError."""
    path = Path(path)
    if not path.exists():
        raise StageError(f"missing dataset {path} (run 02_label.py first)")
    try:
        with np.load(path, allow_pickle=False) as f:
            missing = [k for k in _KEYS if k not in f.files]
            if missing:
                raise StageError(f"{path}: missing keys {', '.join(missing)} "
                                 f"(re-run 02_label.py)")
            arrays = {k: f[k] for k in _KEYS}
    except StageError:
        raise
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as err:
        raise StageError(f"{path}: not a valid dataset .npz ({type(err).__name__}: "
                         f"{str(err).splitlines()[0] if str(err) else 'corrupted'}); "
                         f"re-run 02_label.py") from None
    _validate(path, arrays)
    try:
        meta = json.loads(str(arrays["meta_json"]))
    except json.JSONDecodeError as err:
        raise StageError(f"{path}: meta_json is not valid JSON ({err})") from None
    return WindowDataset(
        task=str(arrays["task"]),
        states=arrays["states"].astype(np.float32),
        starts=arrays["starts"].astype(np.int64),
        episode=arrays["episode"].astype(np.int64),
        labels=arrays["labels"].astype(np.float32),
        is_train=arrays["is_train"].astype(bool),
        mean=arrays["mean"].astype(np.float32),
        std=arrays["std"].astype(np.float32),
        label_names=tuple(str(n) for n in arrays["label_names"]),
        window=int(arrays["window"]),
        stride=int(arrays["stride"]),
        meta=meta,
        row_episode=arrays["row_episode"].astype(np.int64),
    )


def episode_runs(row_episode: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Contiguous runs of equal episode id: (ids, first_row, end_row_exclusive), each (R,)."""
    row_episode = np.asarray(row_episode)
    if row_episode.size == 0:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty, empty
    change = np.flatnonzero(np.diff(row_episode)) + 1
    first = np.concatenate([[0], change]).astype(np.int64)
    end = np.concatenate([change, [row_episode.size]]).astype(np.int64)
    return row_episode[first].astype(np.int64), first, end


def _validate(path: Path, a: dict) -> None:
    """Raise a one-line StageError unless the arrays form a consistent dataset."""
    def bad(msg: str) -> None:
        raise StageError(f"{path}: {msg} (re-run 02_label.py)")

    if int(a["schema_version"]) != SCHEMA_VERSION:
        raise StageError(f"{path}: schema_version {int(a['schema_version'])} but this code reads "
                         f"{SCHEMA_VERSION} (re-run 02_label.py)")
    states, row_ep = a["states"], a["row_episode"]
    starts, episode, labels = a["starts"], a["episode"], a["labels"]
    window = int(a["window"])
    if states.ndim != 2 or states.shape[1] != paper.STATE_DIM:
        bad(f"states have shape {states.shape}, expected (N, {paper.STATE_DIM})")
    if row_ep.shape != (states.shape[0],):
        bad(f"row_episode has shape {row_ep.shape}, expected ({states.shape[0]},)")
    m = starts.shape[0]
    if m == 0:
        bad("no windows")
    n_labels = len(a["label_names"])
    if n_labels == 0 or labels.shape != (m, n_labels):
        bad(f"labels have shape {labels.shape}, expected ({m}, {n_labels}) for label_names "
            f"{list(a['label_names'])}")
    if episode.shape != (m,) or a["is_train"].shape != (m,):
        bad("starts, episode and is_train differ in length")
    if a["mean"].shape != (paper.STATE_DIM,) or a["std"].shape != (paper.STATE_DIM,):
        bad("mean/std are not (24,)")
    if not np.all(np.isfinite(states)):
        bad(f"states contain {int(np.sum(~np.isfinite(states)))} NaN/inf values")
    if not np.all(np.isfinite(labels)):
        bad(f"labels contain {int(np.sum(~np.isfinite(labels)))} NaN/inf values")
    if not (np.all(np.isfinite(a["mean"])) and np.all(np.isfinite(a["std"]))
            and np.all(a["std"] > 0)):
        bad("mean/std are not finite and positive")
    off_level = ~np.isin(labels, np.asarray(paper.WEAK_LABEL_LEVELS, dtype=np.float32))
    if np.any(off_level):
        bad(f"{int(off_level.sum())} labels outside {{0, 0.5, 1}} (e.g. "
            f"{float(labels[off_level][0])})")
    if window < 1 or int(a["stride"]) < 1:
        bad(f"window {window} / stride {int(a['stride'])} must be >= 1")
    ids, first, end = episode_runs(row_ep)
    if len(np.unique(ids)) != len(ids):
        bad("rows of one episode are not contiguous")
    if np.any(starts < 0) or np.any(starts >= states.shape[0]):
        bad("a window starts outside the states array")
    run = np.searchsorted(first, starts, side="right") - 1  # run holding each window's start
    if np.any(ids[run] != episode):
        bad("a window's episode id does not match the episode of its first row")
    short = starts + window > end[run]
    if np.any(short):
        k = int(np.flatnonzero(short)[0])
        bad(f"{int(short.sum())} windows shorter than W={window} or crossing an episode boundary "
            f"(e.g. window {k} of episode {int(episode[k])} starts at row {int(starts[k])}, "
            f"episode ends at row {int(end[run[k]])})")
    train_eps = set(np.unique(episode[a["is_train"]]).tolist())
    val_eps = set(np.unique(episode[~a["is_train"]]).tolist())
    if train_eps & val_eps:
        bad(f"episodes {sorted(train_eps & val_eps)} are on both sides of the split")
