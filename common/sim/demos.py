"""The demonstration files, whoever demonstrates (docs/INTERFACES.md, 01_collect.py): the arrays
stored for one episode, and where the next one goes in a task's demos/ folder."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from common import paper

EPISODE_RE = re.compile(r"^episode_(\d{4,})\.npz$")


def episode_file(ep: dict, task: str, levels, seed_key) -> dict:
    """The arrays stored for one episode (docs/DESIGN.md contract plus what the checks need)."""
    from common.sim import tasks  # the sim stack only here: readers of the files need none of it
    reason = tasks.check(task, ep)
    feats = tasks.features(task, ep)
    out = {k: v for k, v in ep.items() if k not in ("unstable",)}
    out.update(success=np.bool_(reason == ""), failure_reason=np.str_(reason),
               levels=np.asarray(levels, np.float32), seed=np.asarray(seed_key, np.int64),
               unstable=np.str_(ep["unstable"]))
    for name in paper.DIRECTIVES[task]:
        out[f"feature_{name}"] = np.float64(feats[name])
    return out


def episode_paths(task_dir: Path) -> list[Path]:
    """The episode files of a task folder's demos/ (`<run>/data/<task>`), in episode order: the
    one reading of that layout for the label stage and every script that reads the demos."""
    found = {int(m.group(1)): p for p in (Path(task_dir) / "demos").glob("episode_*.npz")
             if (m := EPISODE_RE.match(p.name))}
    return [found[k] for k in sorted(found)]


def next_episode_index(folder: Path) -> int:
    """One past the highest episode_NNNN.npz in folder (0 when there is none): a new episode is
    numbered after every one recorded, and never replaces one."""
    numbers = [int(m.group(1)) for p in Path(folder).glob("episode_*.npz")
               if (m := EPISODE_RE.match(p.name))]
    return max(numbers, default=-1) + 1
