"""Weak labels and window datasets: 02_label.py and common/learn/dataset.py on tiny synthetic demos."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # the repo has no package config; import common/ from the checkout

from common import paper  # noqa: E402
from common.learn.dataset import SCHEMA_VERSION, STD_FLOOR, dataset_path, load_dataset  # noqa: E402
from common.io import StageError, load_script  # noqa: E402

W = paper.WINDOW
LEVELS = paper.WEAK_LABEL_LEVELS

label_stage = load_script(ROOT / "02_label.py", "label_stage")


def write_demo(demos_dir: Path, episode: int, directive: np.ndarray, success: bool = True,
               features: dict | None = None, task: str = "wiping") -> None:
    """One episode_NNNN.npz in the 01_collect contract format.

    state[:, 0] = 1000 * episode + t and state[:, 1] = t, so a window's first state tells which
    episode and step it came from; the other columns are smooth, varied signals.
    """
    T = directive.shape[0]
    t = np.arange(T)
    state = np.sin(0.05 * t[:, None] * (1 + np.arange(24))[None, :] + episode).astype(np.float32)
    state[:, 0] = 1000 * episode + t
    state[:, 1] = t
    names = paper.DIRECTIVES[task]
    features = features or {}
    np.savez(demos_dir / f"episode_{episode:04d}.npz", state=state,
             time_s=t * paper.LEARNING_PERIOD_S, directive=directive.astype(np.float32),
             success=np.bool_(success), failure_reason=np.str_("" if success else "dropped"),
             seed=np.int64(episode),
             **{f"feature_{d}": np.float64(features.get(d, np.nan)) for d in names})


def make_run(run_dir: Path, task: str = "wiping") -> dict:
    """18 successful demos (2 per 3x3 directive combination) + 1 failed one; returns facts."""
    demos_dir = run_dir / "data" / task / "demos"
    demos_dir.mkdir(parents=True)
    (run_dir / "data" / task / "meta.json").write_text(json.dumps(
        {"task": task, "directives": list(paper.DIRECTIVES[task]), "seed": 0, "profile": "smoke",
         "control_period_s": paper.CONTROL_PERIOD_S,
         "sample_period_s": paper.LEARNING_PERIOD_S, "stage": "01_collect"}))
    directives, episode = {}, 0
    for a in LEVELS:
        for b in LEVELS:
            for _ in range(2):
                T = 120 if episode == 0 else 60 + 3 * episode
                d = np.tile([a, b], (T, 1))
                feats = {paper.DIRECTIVES[task][0]: -1.0 - 1.1 * a + 0.01 * episode,
                         paper.DIRECTIVES[task][1]: 12.4 - 6.4 * b}
                if episode == 0:
                    d[65:, 0] = 1.0  # operator changes intent mid-episode (still mostly 0.0)
                if episode == 5:
                    feats[paper.DIRECTIVES[task][0]] = -2.1  # labelled 0.0, behaves like 1.0
                write_demo(demos_dir, episode, d, features=feats, task=task)
                directives[episode] = d
                episode += 1
    write_demo(demos_dir, 99, np.tile([0.5, 0.5], (70, 1)), success=False, task=task)
    return {"directives": directives, "failed": 99, "contradicting": 5}


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("run")
    facts = make_run(run_dir)
    label_stage.main(label_stage.Config(run_dir=run_dir, profile="smoke", tasks=("wiping",),
                                        stride=3, seed=0))
    return run_dir, facts, load_dataset(dataset_path(run_dir, "wiping"))


def test_windows_stay_inside_one_episode(built):
    _, facts, ds = built
    rows = ds.starts[:, None] + np.arange(W)[None, :]
    assert np.all(ds.row_episode[rows] == ds.episode[:, None])
    expected = sum(len(range(0, d.shape[0] - W + 1, 3)) for d in facts["directives"].values())
    assert len(ds) == expected
    assert facts["failed"] not in set(ds.episode.tolist())
    assert ds.meta["skipped_unsuccessful"] == [facts["failed"]]
    win = ds.windows(np.arange(len(ds)))
    assert win.shape == (len(ds), W, 24) and win.dtype == np.float32
    np.testing.assert_allclose(ds.denormalize(win)[:, :, 0], ds.states[rows, 0], atol=1e-2)


def test_label_is_operator_intent_at_window_start(built):
    _, facts, ds = built
    first = ds.states[ds.starts]
    ep, t = (first[:, 0] // 1000).astype(int), first[:, 1].astype(int)
    assert np.array_equal(ep, ds.episode)
    expected = np.stack([facts["directives"][e][s] for e, s in zip(ep, t)])
    np.testing.assert_array_equal(ds.labels, expected)
    # the episode whose intent changes carries both labels
    assert set(ds.labels[ds.episode == 0, 0].tolist()) == {0.0, 1.0}
    assert ds.label_names == paper.DIRECTIVES["wiping"]


def test_split_is_by_episode_and_stratified(built):
    _, facts, ds = built
    train, val = set(ds.episode[ds.split(True)].tolist()), set(ds.episode[ds.split(False)].tolist())
    assert train and val and not train & val
    assert len(train | val) == len(facts["directives"])
    train_combos = {tuple(facts["directives"][e][0]) for e in train}
    assert len(train_combos) == 9  # every 3x3 combination has a training episode


def test_stats_from_training_rows_only(built):
    _, _, ds = built
    train_eps = np.unique(ds.episode[ds.is_train])
    rows = np.isin(ds.row_episode, train_eps)
    np.testing.assert_allclose(ds.mean, ds.states[rows].mean(0), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(ds.std, np.maximum(ds.states[rows].std(0), STD_FLOOR), rtol=1e-5, atol=1e-5)
    assert not np.allclose(ds.mean, ds.states.mean(0), rtol=1e-5, atol=1e-5)


def test_audit_flags_contradicting_demo(built):
    run_dir, facts, ds = built
    assert ds.meta["flagged_demos"] == [facts["contradicting"]]
    out = run_dir / "datasets"
    for suffix in ("_audit.csv", "_audit.md", "_audit.png"):
        assert (out / f"wiping{suffix}").stat().st_size > 0
    assert "5" in (out / "wiping_audit.md").read_text().splitlines()[-1]


def _rewrite(src: Path, dst: Path, **changes) -> Path:
    with np.load(src, allow_pickle=False) as f:
        arrays = {k: f[k] for k in f.files}
    arrays.update(changes)
    np.savez(dst, **arrays)
    return dst


def test_load_refuses_broken_files(built, tmp_path):
    run_dir, _, ds = built
    src = dataset_path(run_dir, "wiping")
    with pytest.raises(StageError, match="missing dataset"):
        load_dataset(tmp_path / "nope.npz")
    corrupt = tmp_path / "corrupt.npz"
    corrupt.write_bytes(src.read_bytes()[:200])
    with pytest.raises(StageError, match="not a valid dataset"):
        load_dataset(corrupt)
    with pytest.raises(StageError, match="schema_version"):
        load_dataset(_rewrite(src, tmp_path / "schema.npz",
                              schema_version=np.int64(SCHEMA_VERSION + 1)))
    states = ds.states.copy()
    states[3, 4] = np.nan
    with pytest.raises(StageError, match="NaN"):
        load_dataset(_rewrite(src, tmp_path / "nan.npz", states=states))
    starts = ds.starts.copy()
    last = np.flatnonzero(ds.episode == ds.episode[0])[-1]
    starts[last] += 3  # now runs past the end of its episode
    with pytest.raises(StageError, match="shorter than W"):
        load_dataset(_rewrite(src, tmp_path / "short.npz", starts=starts))
    labels = ds.labels.copy()
    labels[0, 0] = 0.3
    with pytest.raises(StageError, match="outside"):
        load_dataset(_rewrite(src, tmp_path / "label.npz", labels=labels))
    with np.load(src) as f:
        partial = {k: f[k] for k in f.files if k != "labels"}
    np.savez(tmp_path / "nolabels.npz", **partial)
    with pytest.raises(StageError, match="missing keys labels"):
        load_dataset(tmp_path / "nolabels.npz")


def test_same_seed_same_output(built):
    run_dir, _, ds = built
    out = run_dir / "datasets"
    before = {p: p.read_bytes() for p in (out / "wiping_audit.csv", out / "wiping_audit.md")}
    label_stage.main(label_stage.Config(run_dir=run_dir, profile="smoke", tasks=("wiping",),
                                        stride=3, seed=0))
    again = load_dataset(dataset_path(run_dir, "wiping"))
    for name in ("states", "row_episode", "starts", "episode", "labels", "is_train", "mean", "std"):
        assert np.array_equal(getattr(ds, name), getattr(again, name)), name
    assert ds.meta == again.meta
    assert all(p.read_bytes() == b for p, b in before.items())


def test_cli_missing_data_dir_exits_2_with_one_line(tmp_path):
    proc = subprocess.run([sys.executable, "02_label.py", "--run-dir", str(tmp_path / "empty"),
                           "--profile", "smoke"], cwd=ROOT, capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "01_collect.py" in lines[0], proc.stderr


def test_episode_paths_read_the_writers_names_in_episode_order(tmp_path):
    """The label stage and the scripts list a demos/ folder through one function: episode_NNNN.npz
    files in episode order (10000 after 9999), nothing else the folder holds."""
    from common.sim.demos import episode_paths, next_episode_index
    folder = tmp_path / "data" / "wiping" / "demos"
    folder.mkdir(parents=True)
    for name in ("episode_0002.npz", "episode_10000.npz", "episode_0000.npz", "episode_9999.npz",
                 "episode_1.npz", "episode_0003.npz.tmp", "old_episode_0004.npz", "episode_0005.png"):
        (folder / name).write_bytes(b"")
    got = [p.name for p in episode_paths(tmp_path / "data" / "wiping")]
    assert got == ["episode_0000.npz", "episode_0002.npz", "episode_9999.npz", "episode_10000.npz"]
    assert next_episode_index(folder) == 10001
    assert episode_paths(tmp_path / "data" / "pick_and_place") == []
