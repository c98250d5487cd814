"""Stage 2: weak labels and sliding-window datasets from the demonstrations.

Cuts every successful demonstration into action sequences A_t = [s_t .. s_{t+W-1}] with W =
paper.WINDOW (Section "Policy Learning"), never across episodes, and labels each with the weak
labels y_s in {0, 0.5, 1} of its directives (Section "Disentangled Representation Learning"): the
level the operator declared at the window's first step, `directive[t]` (the paper's demonstrator
annotates intent; we do not infer it from the motion). The split into training and validation is
by episode, stratified by the episode's directive combination; normalisation statistics come from
the training episodes only. A label audit compares each demo's measured feature with its label.

Inputs (written by 01_collect.py, by the script or by a person: `--operator person`):
    DIR/data/<task>/meta.json
    DIR/data/<task>/demos/episode_NNNN.npz   state (T,24), time_s, directive (T,2), success,
                                             failure_reason, feature_<directive>; `operator`
                                             ('person') in a person's demos
Outputs:
    DIR/datasets/<task>.npz          the WindowDataset (common/learn/dataset.py), self-describing
    DIR/datasets/<task>_audit.csv    feature mean/std/n per directive and level, flagged demos
    DIR/datasets/<task>_audit.md     the same as a Markdown table
    DIR/datasets/<task>_audit.png    feature vs level, one panel per directive, a point per demo

Usage:
    python 02_label.py --profile cpu                      # both tasks, results/cpu
    python 02_label.py --run-dir /tmp/run --task wiping --stride 2 --val-fraction 0.2 --seed 0
"""

from __future__ import annotations

import sys
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from tqdm import tqdm

from common import cli, paper
from common.evaluate.tables import markdown_rows
from common.learn.dataset import (STD_FLOOR, WindowDataset, dataset_path,
                            save_dataset)
from common.io import (PROFILES, StageError, check_at_least, check_choice, default_run_dir,
                       ensure_writable_dir, git_revision, pyplot, read_json, run_stage,
                       save_figure, write_csv, write_text)
from common.sim.demos import EPISODE_RE, episode_paths

plt = pyplot()

# Units of each directive's measured feature (docs/DESIGN.md, "Features").
FEATURE_UNITS = {
    ("wiping", "physical"): "mean per-cycle tau4 minimum (N m)",
    ("wiping", "temporal"): "time for 3 wiping cycles (s)",
    ("pick_and_place", "temporal"): "time to place (s)",
    ("pick_and_place", "spatial"): "final placement joint angle (rad)",
}


@dataclass
class Config:
    run_dir: Path | None = None
    """run directory: reads DIR/data/<task>, writes DIR/datasets; default results/<profile>"""
    profile: str = "cpu"
    """profile that made the data (smoke, cpu, paper); recorded in the dataset"""
    tasks: tuple[str, ...] = paper.TASKS
    """tasks to label"""
    stride: int = 1
    """steps between the first states of consecutive windows"""
    val_fraction: float = 0.2
    """fraction of episodes held out for validation (at least one when there are >= 2)"""
    seed: int = 0
    """seed of the train/validation split"""
    window: int = field(default=paper.WINDOW, metadata={"cli": False})
    """W, states per action sequence (Tables of hyperparameters)"""

    def __post_init__(self) -> None:
        check_choice("profile", self.profile, PROFILES)
        self.tasks = tuple(self.tasks)
        for t in self.tasks:
            check_choice("task", t, paper.TASKS)
        self.run_dir = cli.as_path(self.run_dir, default_run_dir(self.profile))
        check_at_least(self, 0, "seed")
        if self.stride < 1 or self.window < 1:
            raise StageError(f"stride ({self.stride}) and window ({self.window}) must be >= 1")
        if not 0.0 <= self.val_fraction < 1.0:
            raise StageError(f"--val-fraction must be in [0, 1), got {self.val_fraction}")


@dataclass
class Demo:
    """One successful demonstration as read from episode_NNNN.npz."""

    episode: int
    path: Path
    state: np.ndarray  # (T, 24) float32
    directive: np.ndarray  # (T, 2) float32 levels
    features: dict  # directive name -> float (NaN when not produced)
    operator: str = "script"  # who demonstrated: the `operator` key of a person's demo, else the script


def read_demos(task_dir: Path, names: tuple[str, ...], window: int):
    """Successful demos with at least W states, plus the episode ids skipped and why."""
    files = episode_paths(task_dir)
    if not files:
        raise StageError(f"no demos in {task_dir / 'demos'} (run 01_collect.py first)")
    demos, unsuccessful, too_short = [], [], []
    for path in tqdm(files, desc=f"read {task_dir.name}", disable=not sys.stderr.isatty()):
        episode = int(EPISODE_RE.match(path.name).group(1))
        try:
            with np.load(path, allow_pickle=False) as f:
                for key in ("state", "directive", "success"):
                    if key not in f.files:
                        raise StageError(f"{path}: missing key {key!r} (re-run 01_collect.py)")
                success = bool(f["success"])
                state = f["state"].astype(np.float32)
                directive = f["directive"].astype(np.float32)
                features = {d: float(f[f"feature_{d}"]) if f"feature_{d}" in f.files else np.nan
                            for d in names}
                operator = str(f["operator"]) if "operator" in f.files else "script"
        except StageError:
            raise
        except Exception as err:  # numpy/zipfile raise many types for a damaged file
            raise StageError(f"{path}: cannot read demo ({type(err).__name__}); "
                             f"re-run 01_collect.py") from None
        if not success:
            unsuccessful.append(episode)
            continue
        if state.ndim != 2 or state.shape[1] != paper.STATE_DIM:
            raise StageError(f"{path}: state has shape {state.shape}, expected (T, 24)")
        if directive.shape != (state.shape[0], len(names)):
            raise StageError(f"{path}: directive has shape {directive.shape}, expected "
                             f"({state.shape[0]}, {len(names)})")
        if not np.all(np.isfinite(state)):
            raise StageError(f"{path}: state contains NaN/inf")
        if not np.all(np.isin(directive, np.asarray(paper.WEAK_LABEL_LEVELS, np.float32))):
            raise StageError(f"{path}: directive levels outside {{0, 0.5, 1}}")
        if state.shape[0] < window:
            too_short.append(episode)
            continue
        demos.append(Demo(episode, path, state, directive, features, operator))
    return demos, unsuccessful, too_short


def split_episodes(combos: list[tuple], val_fraction: float, rng: np.random.Generator) -> np.ndarray:
    """Boolean is_val per episode, stratified by directive combination.

    Takes max(1, round(val_fraction * n)) validation episodes (none for n < 2, never all), one
    at a time from the combination with the largest share still in training, so every
    combination keeps at least one training episode whenever it has two or more.
    """
    n = len(combos)
    n_val = 0 if n < 2 else min(n - 1, max(1, int(round(val_fraction * n))))
    groups: dict[tuple, list[int]] = {}
    for i, c in enumerate(combos):
        groups.setdefault(c, []).append(i)
    keys = list(groups)
    order = rng.permutation(len(keys))  # ties between combinations broken at random
    members = {k: list(rng.permutation(groups[k])) for k in keys}
    is_val = np.zeros(n, dtype=bool)
    for _ in range(n_val):
        # prefer combinations that keep a training episode after giving one away
        candidates = [keys[j] for j in order if len(members[keys[j]]) > 1] or \
                     [keys[j] for j in order if members[keys[j]]]
        best = max(candidates, key=lambda k: len(members[k]) / len(groups[k]))
        is_val[members[best].pop()] = True
    return is_val


def audit(task: str, names: tuple[str, ...], demos: list[Demo], labels: np.ndarray):
    """Per directive and level: feature mean/std/n, windows, and demos that contradict the label.

    A demo's level is the level it held for most of its steps. It is flagged when its feature is
    closer to another level's mean than to its own level's mean.
    """
    rows, points = [], []
    flagged: set[int] = set()
    for j, d in enumerate(names):
        level = np.array([_majority(demo.directive[:, j]) for demo in demos])
        feature = np.array([demo.features[d] for demo in demos], dtype=float)
        means = {}
        for lv in paper.WEAK_LABEL_LEVELS:
            vals = feature[(level == lv) & np.isfinite(feature)]
            if vals.size:
                means[lv] = float(vals.mean())
        flags = np.zeros(len(demos), dtype=bool)
        for i, (lv, x) in enumerate(zip(level, feature)):
            if np.isfinite(x) and lv in means and len(means) > 1:
                own = abs(x - means[lv])
                flags[i] = any(abs(x - m) < own for o, m in means.items() if o != lv)
        flagged |= {demos[i].episode for i in np.flatnonzero(flags)}
        for lv, lname in zip(paper.WEAK_LABEL_LEVELS, paper.LEVEL_NAMES[d]):
            at = level == lv
            vals = feature[at & np.isfinite(feature)]
            rows.append(dict(
                directive=d, level=lv, level_name=lname, n=int(vals.size),
                mean=float(vals.mean()) if vals.size else np.nan,
                std=float(vals.std(ddof=1)) if vals.size > 1 else np.nan,
                n_missing=int(np.sum(at & ~np.isfinite(feature))),
                n_windows=int(np.sum(labels[:, j] == lv)),
                flagged=" ".join(str(demos[i].episode) for i in np.flatnonzero(at & flags)),
            ))
        points.append((d, level, feature, flags))
    return pd.DataFrame(rows), points, sorted(flagged)


def _majority(levels: np.ndarray) -> float:
    values, counts = np.unique(levels, return_counts=True)
    return float(values[np.argmax(counts)])


def audit_markdown(task: str, table: pd.DataFrame, flagged: list[int]) -> str:
    lines = [f"# Label audit: {task}", "",
             "Measured feature per directive and weak-label level over the successful demos "
             "(level = the one held for most of the episode). A demo is flagged when its feature "
             "is closer to another level's mean than to its own. `windows` counts the windows whose "
             "weak label (intent at the window's first step) is that level.", ""]
    rows = [[r.directive, FEATURE_UNITS[(task, r.directive)], f"{r.level:.1f}", r.level_name,
             str(r.n), f"{r.mean:.4g}", f"{r.std:.3g}", str(r.n_missing), str(r.n_windows),
             str(r.flagged or "-")] for r in table.itertuples()]
    lines += markdown_rows(["directive", "feature", "level", "name", "n", "mean", "std", "missing",
                            "windows", "flagged"], rows)
    lines.append("")
    for d, part in table.groupby("directive", sort=False):
        m = part["mean"].to_numpy()
        m = m[np.isfinite(m)]
        trend = ("increasing" if np.all(np.diff(m) > 0) else
                 "decreasing" if np.all(np.diff(m) < 0) else "not monotonic")
        lines.append(f"- {d}: level means {trend} in the level")
    lines.append(f"- flagged episodes: {', '.join(map(str, flagged)) if flagged else 'none'}")
    return "\n".join(lines) + "\n"


def audit_figure(task: str, points: list):
    fig, axes = plt.subplots(1, len(points), figsize=(4.5 * len(points), 3.6), squeeze=False)
    for ax, (d, level, feature, flags) in zip(axes[0], points):
        ok = np.isfinite(feature)
        # deterministic horizontal spread so points at one level do not overlap
        jitter = (np.arange(len(level)) % 7 - 3) * 0.02
        ax.scatter(level[ok & ~flags] + jitter[ok & ~flags], feature[ok & ~flags], s=14,
                   color="tab:blue", label="demo")
        if np.any(ok & flags):
            ax.scatter(level[ok & flags] + jitter[ok & flags], feature[ok & flags], s=22,
                       color="tab:red", marker="x", label="flagged")
        for lv in paper.WEAK_LABEL_LEVELS:
            vals = feature[ok & (level == lv)]
            if vals.size:
                ax.hlines(vals.mean(), lv - 0.12, lv + 0.12, color="k")
        ax.set_xticks(paper.WEAK_LABEL_LEVELS,
                      [f"{lv:.1f}\n{n}" for lv, n in zip(paper.WEAK_LABEL_LEVELS,
                                                         paper.LEVEL_NAMES[d])])
        ax.set_xlabel(f"weak label y ({d})")
        ax.set_ylabel(FEATURE_UNITS[(task, d)])
        ax.set_title(f"{task}: {d}")
        ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def label_task(cfg: Config, task: str) -> str:
    """Build, save and audit one task's dataset; returns its part of the summary line."""
    task_dir = cfg.run_dir / "data" / task
    names = paper.DIRECTIVES[task]
    data_meta = read_json(task_dir / "meta.json")
    if tuple(data_meta.get("directives", names)) != names:
        raise StageError(f"{task_dir / 'meta.json'} names directives {data_meta['directives']}, "
                         f"expected {list(names)}")
    demos, unsuccessful, too_short = read_demos(task_dir, names, cfg.window)
    if not demos:
        raise StageError(f"{task}: no successful demo with at least W={cfg.window} states in "
                         f"{task_dir / 'demos'}")

    # Sliding windows A_t, each inside one episode; weak label = operator's intent at t.
    states, row_episode, starts, episode, labels = [], [], [], [], []
    offset = 0
    for demo in demos:
        t = np.arange(0, demo.state.shape[0] - cfg.window + 1, cfg.stride)
        states.append(demo.state)
        row_episode.append(np.full(demo.state.shape[0], demo.episode, dtype=np.int64))
        starts.append(offset + t)
        episode.append(np.full(t.size, demo.episode, dtype=np.int64))
        labels.append(demo.directive[t])
        offset += demo.state.shape[0]
    states, row_episode = np.concatenate(states), np.concatenate(row_episode)
    starts, episode = np.concatenate(starts), np.concatenate(episode)
    labels = np.concatenate(labels).astype(np.float32)

    # Split by episode, stratified by the directive combination the episode starts with.
    rng = np.random.default_rng(cfg.seed)
    combos = [tuple(demo.directive[0].tolist()) for demo in demos]
    is_val_ep = split_episodes(combos, cfg.val_fraction, rng)
    val_eps = {demo.episode for demo, v in zip(demos, is_val_ep) if v}
    is_train = ~np.isin(episode, sorted(val_eps))
    train_rows = ~np.isin(row_episode, sorted(val_eps))
    mean = states[train_rows].mean(axis=0).astype(np.float32)
    std = states[train_rows].std(axis=0).astype(np.float32)
    std = np.maximum(std, STD_FLOOR).astype(np.float32)
    train_combos = {c for c, v in zip(combos, is_val_ep) if not v}
    combos_without_train = sorted(set(combos) - train_combos)

    table, points, flagged = audit(task, names, demos, labels)
    out_dir = ensure_writable_dir(cfg.run_dir / "datasets")
    meta = dict(
        stage="02_label", task=task, config={k: str(v) if isinstance(v, Path) else v
                                             for k, v in asdict(cfg).items()},
        seed=cfg.seed, profile=cfg.profile, git_revision=git_revision(),
        data_meta=data_meta, data_dir=str(task_dir),
        sources=[str(demo.path) for demo in demos],
        skipped_unsuccessful=unsuccessful, skipped_too_short=too_short,
        train_episodes=sorted(set(episode[is_train].tolist())), val_episodes=sorted(val_eps),
        split="by episode, stratified by the directive combination at the episode's first step",
        combos_without_train_episode=[list(c) for c in combos_without_train],
        label_rule="y_s = directive[t] at the window's first step (operator's declared intent)",
        std_floor=STD_FLOOR.tolist(), flagged_demos=flagged,
    )
    person = [demo.episode for demo in demos if demo.operator == "person"]
    if person:  # (absent where every demo is the script's, as before)
        meta["person_episodes"] = person
    ds = WindowDataset(task=task, states=states, starts=starts, episode=episode, labels=labels,
                       is_train=is_train, mean=mean, std=std, label_names=names,
                       window=cfg.window, stride=cfg.stride, meta=meta, row_episode=row_episode)
    save_dataset(dataset_path(cfg.run_dir, task), ds)
    write_csv(out_dir / f"{task}_audit.csv", table)
    write_text(out_dir / f"{task}_audit.md", audit_markdown(task, table, flagged))
    save_figure(out_dir / f"{task}_audit.png", audit_figure(task, points))

    counts = "; ".join(
        f"{d} " + " ".join(f"{n}={int(np.sum(labels[:, j] == lv))}"
                           for lv, n in zip(paper.WEAK_LABEL_LEVELS, paper.LEVEL_NAMES[d]))
        for j, d in enumerate(names))
    print(f"{task}: windows per level: {counts}")
    if unsuccessful or too_short:
        print(f"{task}: skipped {len(unsuccessful)} unsuccessful and {len(too_short)} "
              f"shorter-than-W demos")
    if combos_without_train:
        print(f"{task}: warning: directive combinations with no training episode: "
              f"{combos_without_train}")
    who = f" ({len(person)} of {len(demos)} demos from a person)" if person else ""
    return (f"{task}.npz {len(starts)} windows{who}, {len(demos) - len(val_eps)} train / "
            f"{len(val_eps)} val episodes, {len(unsuccessful)} skipped, flagged demos: "
            f"{', '.join(map(str, flagged)) if flagged else 'none'}")


def main(cfg: Config) -> None:
    for task in cfg.tasks:  # check every input before writing anything
        if not (cfg.run_dir / "data" / task / "meta.json").exists():
            raise StageError(f"no demonstrations for {task} in {cfg.run_dir / 'data' / task} "
                             f"(run 01_collect.py first)")
    parts = [label_task(cfg, task) for task in cfg.tasks]
    print(f"02_label: wrote {cfg.run_dir / 'datasets'}: " + "; ".join(parts))


def parse_args(argv: list[str] | None = None) -> Config:
    return cli.parse(Config, argv, __doc__.splitlines()[0],
                     choices={"profile": PROFILES, "tasks": paper.TASKS}, repeat={"tasks": "task"})


if __name__ == "__main__":
    run_stage(lambda: main(parse_args()))
