"""The frames 05_tables.py renders: TSR and MDE cells with their spread, the action-chunking and
online-switch measures, the reference lines, independent starts, seeds and the object-offset cost.

Every function reads the files stages 01-04 wrote and returns a pandas frame (05_tables.py writes
them as CSV and renders Markdown / LaTeX). Nothing here decides a verdict (common/evaluate/claims.py does).

MDE, as the paper writes it (Appendix "Evaluation Metrics Details"): x = (z_k + 2) / 4 with z_k as
commanded, a least-squares line through the successful rollouts' features, compared with the
reference line. That raw value is the primary one everywhere. An *oriented* variant stands beside
it (paper.CHOICES "mde_orientation"): one rule for all four models, decided on training-side data
only, namely the sign of the Spearman correlation between the latent mean mu_k and directive d's
labels on the validation windows (latents.json, 03_train.py); where it is negative, x = 1 - x.

Spread (paper.CHOICES "intervals"): the grid is run over K matched sets of initial conditions
(common/evaluate/rollout.py INIT_SETS). Set 0 is the paper's protocol (one rollout per z setting); "pooled"
fits all K sets' points together, and its 95% interval is a percentile bootstrap over the sets
(metrics.set_resamples: one resample matrix per task, shared by every model, so model
comparisons are paired). The per-set values are kept in the CSVs.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from common import paper
from common.evaluate import metrics, rollout
from common.learn.dataset import VAL_WINDOWS
from common.learn.latents import latents_moved
from common.io import StageError, read_json, write_csv
from common.paper import LATENT_AXES as AXES, TABLE_ROW_ORDER as ROW_ORDER, table_directives
from common.evaluate.rollout import SWITCH_SCHEMES

PROPOSED = paper.PROPOSED_MODELS
VARIANTS = ("raw", "oriented")


def seed_run_dir(run_dir: Path, seed: int) -> Path:
    """Where training seed `seed` of a run lives: the run itself for seed 0, RUN/seeds/seed<k>
    for the others (reproduce_all.sh --seeds, experiments/seeds.toml)."""
    return Path(run_dir) if seed == 0 else Path(run_dir) / "seeds" / f"seed{seed}"


def seed_run_dirs(run_dir: Path) -> dict[int, Path]:
    """Every training seed a run holds: {0: the run} and each RUN/seeds/seed<k> there."""
    runs = {0: Path(run_dir)}
    for d in sorted((Path(run_dir) / "seeds").glob("seed*")):
        if d.name[4:].isdigit():
            runs[int(d.name[4:])] = d
    return runs


def weights_path(run_dir: Path, task: str, model: str) -> Path:
    """The evaluated weights 03_train.py writes for (task, model) under a run."""
    return Path(run_dir) / "checkpoints" / task / model / "weights.pt"


DEV_STARTS = "dev_starts"  # under the main run: the evaluated weights on the development starts


def dev_starts_path(run_dir: Path, task: str, model: str, seed: int) -> Path:
    """Where scripts/dev_starts.py keeps training seed `seed`'s 50 development-start records."""
    return Path(run_dir) / DEV_STARTS / f"{task}_{model}_seed{seed}.csv"


def evaluated_digest(run_dir: Path, task: str, model: str) -> str | None:
    """models.weights_digest of the weights a (seed) run evaluates, or None where it has none."""
    from common.learn import models  # torch: imported only where weights are read
    path = weights_path(run_dir, task, model)
    if not path.exists():
        return None
    return models.weights_digest(models.load_checkpoint(path)[0]["state_dict"])


def start_records(specs: list, outcomes: list, before: dict, after: dict) -> pd.DataFrame:
    """One row per independent start rolled out (rollout.starts_specs, run_batch's results): the
    columns of `before`, the start and its outcome, then the columns of `after`."""
    return pd.DataFrame([dict(**before, start=s.trial, start_seed=s.seed,
                              success=not r["failure_reason"], failure_reason=r["failure_reason"],
                              duration_s=round(r["duration_s"], 3), **after)
                         for s, r in zip(specs, outcomes)])


def roll_dev_starts(path: Path, task: str, make_policy, keys: dict, digest: str) -> tuple[pd.DataFrame, float | None]:
    """The development-start records at path of the weights with this digest: kept where they
    are current (current_dev_starts), else rolled out now, make_policy() on rollout's development
    starts in one batch, and written (the columns of `keys`, each start and its outcome, the
    digest and the numerics); with the seconds the rollout took, None where nothing rolled out."""
    numerics = rollout.eval_numerics()
    old = current_dev_starts(path, digest, numerics)
    if old is not None:
        return old, None
    specs = rollout.starts_specs(rollout.START_SPLITS["dev"])
    t0 = time.perf_counter()
    rows = start_records(specs, rollout.run_batch(task, make_policy(), specs), keys,
                         dict(weights_digest=digest, eval_numerics=numerics))
    write_csv(path, rows)
    return rows, time.perf_counter() - t0


def current_dev_starts(path: Path, digest: str | None, numerics: str) -> pd.DataFrame | None:
    """The development-start records at path if they were made with the weights of this digest
    under these evaluation numerics (rollout.eval_numerics), else None. Records older than the
    float64 evaluation have no eval_numerics column, and are not current."""
    if digest is None or not Path(path).exists():
        return None
    rows = pd.read_csv(path, keep_default_na=False)
    if (len(rows) and "eval_numerics" in rows and (rows["weights_digest"] == digest).all()
            and (rows["eval_numerics"] == numerics).all()):
        return rows
    return None


def dev_outcomes(run_dir: Path, task: str, model: str, seeds: list[int]) -> pd.DataFrame | None:
    """(start seed x training seed) success matrix on the development starts of the weights every
    seed run evaluates now, or None unless every seed's records are current."""
    cols = {}
    for s in seeds:
        path = dev_starts_path(run_dir, task, model, s)
        if not path.exists():  # before the digest: reading the weights costs a checkpoint load
            return None
        rows = current_dev_starts(path, evaluated_digest(seed_run_dir(run_dir, s), task, model),
                                  rollout.eval_numerics())
        if rows is None:
            return None
        cols[s] = pd.Series(as_bool(rows["success"]), index=rows["start_seed"].to_numpy())
    frame = pd.DataFrame(cols)
    if frame.isna().any().any():
        raise StageError(f"{task}/{model}: the seeds' development-start records hold different starts")
    return frame.astype(bool)


def warn(cfg, message: str) -> None:
    """Record a warning once in cfg.warnings (05's manifest) and print it; cfg None: print only
    (a tool with no manifest, e.g. scripts/steer.py)."""
    if cfg is None or message not in cfg.warnings:
        if cfg is not None:
            cfg.warnings.append(message)
        print(f"warning: {message}", file=sys.stderr)


def as_bool(values: pd.Series) -> np.ndarray:
    return values.map(lambda v: str(v).strip().lower() in ("true", "1", "1.0", "yes")).to_numpy(bool)


# ------------------------------------------------------------------------------------- inputs
def read_rollouts(run_dir: Path, task: str, model: str) -> pd.DataFrame | None:
    """rollouts.csv of one model, or None if the model was not run."""
    path = run_dir / "rollouts" / task / model / "rollouts.csv"
    if not path.exists():
        return None
    try:
        df = pd.read_csv(path)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
        raise StageError(f"{path} is not a readable CSV: {err}") from None
    needed = ["kind", "z1", "z2", "z3", "weighting", "success"]
    needed += [f"feature_{d}" for d in paper.DIRECTIVES[task]]
    missing = [c for c in needed if c not in df.columns]
    if missing:
        raise StageError(f"{path} lacks columns {', '.join(missing)}")
    df["success"] = as_bool(df["success"])
    if "init_set" not in df.columns:
        df["init_set"] = 0
    if "zero_offset" in df.columns:
        df["zero_offset"] = as_bool(df["zero_offset"])
    return df


def read_reference_lines(cfg, run_dir: Path, task: str) -> dict[str, tuple | None]:
    """Our reference line (a, b, n trials, {level: mean feature}) per directive from the
    successful reference trials."""
    path = run_dir / "data" / task / "reference" / "features.csv"
    if not path.exists():
        warn(cfg, f"{path} missing: no reference lines, MDE cells of {task} show 'no ref'")
        return {d: None for d in paper.DIRECTIVES[task]}
    df = pd.read_csv(path)
    missing = [c for c in ("directive", "level", "success", "feature") if c not in df.columns]
    if missing:
        raise StageError(f"{path} lacks columns {', '.join(missing)}")
    df = df[as_bool(df["success"]) & np.isfinite(df["feature"].astype(float))]
    lines: dict[str, tuple | None] = {}
    for d in paper.DIRECTIVES[task]:
        rows = df[df["directive"] == d]
        if rows["level"].nunique() < 2:
            warn(cfg, f"{path}: fewer than two levels with a successful {d} trial; no line")
            lines[d] = None
            continue
        a, b = metrics.reference_line(rows["level"], rows["feature"])
        means = rows.groupby("level")["feature"].mean()
        lines[d] = (a, b, len(rows), {float(k): float(v) for k, v in means.items()})
    return lines


# When a latent's orientation is undetermined (paper.CHOICES "mde_orientation", fixed from these
# reasons before the tables were read): |Spearman| below the two-sided 5% critical value of a rank
# correlation over the VAL_WINDOWS validation windows (z / sqrt(n - 1); the windows overlap, so
# this is a lenient bar), or a KL per dim below the information a Gaussian pair with that
# correlation carries, -1/2 log(1 - rho^2) nats (the KL bounds what z_k carries about the window,
# hence about its label).
ORIENT_MIN_ABS_SPEARMAN = metrics.Z95 / math.sqrt(VAL_WINDOWS - 1)  # 0.061
ORIENT_MIN_KL = -0.5 * math.log(1.0 - ORIENT_MIN_ABS_SPEARMAN ** 2)  # 0.0019 nats
UNDETERMINED = 0  # the orientation of an axis left raw because its latent carries no information


def read_orientation(cfg, run_dir: Path, task: str, model: str) -> dict[tuple[int, str], int]:
    """+1 / -1 per (latent axis, directive): the sign of the Spearman between mu_k and the
    directive's labels on the validation windows (latents.json 'per_dim'), the same rule for every
    model; UNDETERMINED (left raw) where the dim's KL is below ORIENT_MIN_KL or |Spearman| below
    ORIENT_MIN_ABS_SPEARMAN; +1 where the file or the value is missing (warned)."""
    out = {(a, d): 1 for a in AXES for d in paper.DIRECTIVES[task]}
    path = run_dir / "checkpoints" / task / model / "latents.json"
    if not path.exists():
        warn(cfg, f"{path} missing: {task}/{model}'s oriented MDE equals its raw MDE")
        return out
    per_dim = read_json(path).get("per_dim", {})
    for a in AXES:
        for d in paper.DIRECTIVES[task]:
            dim = per_dim.get(f"z{a}", {})
            rho, kl = dim.get("spearman", {}).get(d), dim.get("kl", math.nan)
            if rho is None or not np.isfinite(rho):
                warn(cfg, f"{path}: no Spearman of z{a} with {d}; oriented as raw")
            elif kl < ORIENT_MIN_KL or abs(rho) < ORIENT_MIN_ABS_SPEARMAN:
                out[(a, d)] = UNDETERMINED
            elif rho < 0:
                out[(a, d)] = -1
    return out


def latent_kl(run_dir: Path, task: str, model: str) -> dict[str, float]:
    """KL per latent dim on the validation windows (latents.json), {} when missing."""
    path = run_dir / "checkpoints" / task / model / "latents.json"
    if not path.exists():
        return {}
    return {k: float(v["kl"]) for k, v in read_json(path).get("per_dim", {}).items()}


def latents_frame(run_dir: Path, tasks) -> pd.DataFrame:
    """KL per latent dim of every model (latents.json), one row per (task, model)."""
    rows = []
    for task in tasks:
        for model in ROW_ORDER:
            kl = latent_kl(run_dir, task, model)
            if kl:
                rows.append({"task": task, "model": model, **{f"kl_{k}": v for k, v in kl.items()},
                             "kl_total": sum(kl.values()),
                             "against_last_iterate": latents_against_last(run_dir, task, model)})
    return pd.DataFrame(rows)


def latents_against_last(run_dir: Path, task: str, model: str) -> str:
    """The latents the evaluated weights open or close against the last iterate's
    (latents_last.json, written where weights.pt holds averaged weights): "none", or "" where the
    last iterate is what is evaluated."""
    folder = run_dir / "checkpoints" / task / model
    if not (folder / "latents_last.json").exists():
        return ""
    moved = latents_moved(read_json(folder / "latents_last.json"), read_json(folder / "latents.json"))
    return "; ".join(moved) or "none"


# ------------------------------------------------------------------------------- grid cells
def grid_rows(df: pd.DataFrame) -> pd.DataFrame:
    """The grid rollouts of every matched set (not the zero-offset repeat)."""
    g = df[(df["kind"] == "grid") & (df["weighting"] == paper.DEFAULT_WEIGHTING)]
    if "zero_offset" in g.columns:
        g = g[~g["zero_offset"].astype(bool)]
    return g


def axis_rows(cfg, grid: pd.DataFrame, axis: int) -> pd.DataFrame:
    """Rollouts on latent axis `axis` (z_j = 0 for every j != axis; the all-zero setting belongs to
    every axis), successful only unless cfg.features_from_failed."""
    others = [f"z{j}" for j in AXES if j != axis]
    on_axis = grid[(grid[others] == 0.0).all(axis=1)]
    return on_axis if cfg.features_from_failed else on_axis[on_axis["success"]]


def cell_sums(rows: pd.DataFrame, axis: int, directive: str, sets: list[int],
              orientation: int | dict[int, int]) -> np.ndarray:
    """(K, 5) line sums per matched set of (x, feature) on one axis; x mirrored if orientation -1
    (one for all sets, or per set: pooled over run dirs, each set takes its own run's)."""
    out = np.zeros((len(sets), 5))
    col = f"feature_{directive}"
    for i, k in enumerate(sets):
        r = rows[rows["init_set"] == k]
        y = r[col].to_numpy(np.float64)
        o = orientation[k] if isinstance(orientation, dict) else orientation
        x = metrics.z_to_x(o * r[f"z{axis}"].to_numpy(np.float64))
        keep = np.isfinite(y)
        out[i] = metrics.line_sums(x[keep], y[keep])
    return out


def _fmt_values(vals) -> str:
    return " ".join("nan" if not np.isfinite(v) else f"{v:.6g}" for v in vals)


class Spread:
    """One grid statistic over K matched sets: set 0, the pooled value, the per-set values and
    the bootstrap replicates of the pooled value (one resample matrix per task)."""

    def __init__(self, per_set_stat, pooled_stat):
        self.per_set = np.asarray(per_set_stat, np.float64)
        self.set0 = float(self.per_set[0]) if self.per_set.size else math.nan
        self.pooled = float(pooled_stat)
        self.reps = None
        self.lo = self.hi = self.defined = math.nan

    def with_reps(self, reps: np.ndarray) -> "Spread":
        self.reps = np.asarray(reps, np.float64)
        self.lo, self.hi = metrics.percentile_interval(self.reps)
        self.defined = metrics.defined_share(self.reps)
        return self


def tsr_spread(grid: pd.DataFrame, sets: list[int], counts: np.ndarray) -> tuple[Spread, int, int]:
    k = np.array([grid.loc[grid["init_set"] == s, "success"].sum() for s in sets], np.float64)
    n = np.array([(grid["init_set"] == s).sum() for s in sets], np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        per_set = 100.0 * k / n
        reps = 100.0 * (counts @ k) / (counts @ n)
    sp = Spread(per_set, 100.0 * k.sum() / n.sum() if n.sum() else math.nan)
    return sp.with_reps(reps), int(k.sum()), int(n.sum())


def mde_spread(sums: np.ndarray, ref, counts: np.ndarray) -> tuple[Spread, int, int]:
    per_set = metrics.mde_from_sums(sums, ref)
    pooled = float(metrics.mde_from_sums(sums.sum(0), ref))
    sp = Spread(per_set, pooled).with_reps(metrics.mde_from_sums(counts @ sums, ref))
    return sp, int(sums[0, 0]), int(sums[:, 0].sum())


# Pooled over run dirs (training seeds), matched set s of run r is the cluster r * SET_STRIDE + s.
SET_STRIDE = 1000


def _as_dirs(run_dir: Path | list[Path]) -> list[Path]:
    """One run dir, or a list of them (other training seeds, pooled), as a list."""
    return [Path(run_dir)] if isinstance(run_dir, (str, Path)) else [Path(d) for d in run_dir]


def _runs_grid(cfg, dirs: list[Path], task: str, model: str, warn_missing: bool):
    """(the model's grid rows of every run dir, set ids made unique per run, or None where no run
    has rollouts; its orientation per (axis, directive) per set id)."""
    grids, orient = [], {}
    for r, d in enumerate(dirs):
        df = read_rollouts(d, task, model)
        if df is None:
            if warn_missing:
                warn(cfg, f"{d}/rollouts/{task}/{model}/rollouts.csv missing: row shows 'not run'")
            continue
        g = grid_rows(df).copy()
        g["init_set"] = g["init_set"].astype(int) + r * SET_STRIDE
        o = read_orientation(cfg, d, task, model)
        for s in g["init_set"].unique():
            orient[int(s)] = o
        grids.append(g)
    return (pd.concat(grids, ignore_index=True) if grids else None), orient


def _orientation(orient: dict[int, dict], key) -> int:
    """The orientation of one (axis, directive) over the sets: the runs' common value, else
    UNDETERMINED (the runs disagree); 1 where no set has rollouts."""
    vals = {o[key] for o in orient.values()}
    return vals.pop() if len(vals) == 1 else (1 if not vals else UNDETERMINED)


def results_frame(cfg, run_dir: Path | list[Path], task: str, warn_missing: bool = True,
                  ref_dir: Path | None = None):
    """One task's results table as a tidy frame, and the bootstrap replicates of its cells.
    run_dir: one run dir, or a list of run dirs of the same data and protocol (other training
    seeds) pooled: each run's matched sets are clusters of their own (set 0 = run 0's set 0), the
    bootstrap resamples over seeds x sets, and the oriented MDE mirrors each run's sets by that
    run's own latents (`orientation` then reads 0 where the runs disagree). ref_dir: the run dir
    whose reference lines the MDEs are measured against (default the first run dir; the tuned
    rows' run dir shares the main run's data, whose references it reads).

    Rows: one per (model, metric, axis, directive). Columns: `set0` (matched set 0, the paper's
    protocol), `pooled` (all sets), `ci_lo`/`ci_hi` (bootstrap 95% of the pooled value over sets;
    infinite where it is undefined in too many resamples), `defined_pct` (the resamples in which
    it is defined),
    `per_set`, `n_points_set0`/`n_points` (rollouts behind the cell), the same for the oriented
    MDE (`oriented_*`, with `orientation`), the paper's value, `diff` = pooled - paper, `status`.
    `ours` repeats `pooled` (raw), the value the seeds summary and the claims read.
    Returns (frame, reps) with reps[(model, metric, axis, directive, variant)] the replicates."""
    dirs = _as_dirs(run_dir)
    refs = read_reference_lines(cfg, Path(ref_dir) if ref_dir else dirs[0], task)
    runs = {m: _runs_grid(cfg, dirs, task, m, warn_missing) for m in ROW_ORDER}
    grids = {m: g for m, (g, _) in runs.items()}
    all_sets = sorted({int(k) for g in grids.values() if g is not None for k in g["init_set"].unique()})
    sets = all_sets or [0]
    counts = metrics.set_resamples(len(sets))
    records, reps = [], {}
    for model in ROW_ORDER:
        grid, set_orient = grids[model], runs[model][1]
        orient = {key: _orientation(set_orient, key) for key in
                  [(a, d) for a in AXES for d in paper.DIRECTIVES[task]]} if grid is not None else {}
        base = {"task": task, "model": model, "model_label": paper.MODEL_LABELS[model],
                "n_sets": len(sets)}
        pk, pn = paper.PAPER_RESULTS[task][model]["tsr"]
        ppct = 100.0 * pk / pn
        rec = {**base, "metric": "tsr", "axis": 0, "directive": "", "paper": ppct,
               "paper_k": pk, "paper_n": pn, "orientation": 0}
        if grid is None or not len(grid):
            records.append({**rec, "status": "not run", "k": 0, "n": 0})
        else:
            sp, k, n = tsr_spread(grid, sets, counts)
            s0 = grid[grid["init_set"] == sets[0]]
            records.append({**rec, "status": "ok", "k_set0": int(s0["success"].sum()),
                            "n_set0": len(s0), "k": k, "n": n, **_spread_cols(sp, ""),
                            **_spread_cols(sp, "oriented_"), "n_points_set0": len(s0),
                            "n_points": n, "ours": sp.pooled, "diff": sp.pooled - ppct})
            for v in VARIANTS:
                reps[(model, "tsr", 0, "", v)] = sp.reps
        for axis in AXES:
            for d in table_directives(task):
                pv = paper.PAPER_RESULTS[task][model]["mde"][(axis, d)]
                rec = {**base, "metric": "mde", "axis": axis, "directive": d,
                       "paper": math.nan if pv is None else pv, "paper_k": 0, "paper_n": 0}
                if grid is None or not len(grid):
                    records.append({**rec, "status": "not run", "orientation": 1})
                    continue
                if refs[d] is None:
                    records.append({**rec, "status": "no ref", "orientation": orient[(axis, d)]})
                    continue
                rows = axis_rows(cfg, grid, axis)
                cols = {"orientation": orient[(axis, d)]}
                o_ = {s: o[(axis, d)] if o[(axis, d)] != UNDETERMINED else 1  # left raw
                      for s, o in set_orient.items()}
                for v, o, prefix in (("raw", 1, ""), ("oriented", o_, "oriented_")):
                    sp, n0, n = mde_spread(cell_sums(rows, axis, d, sets, o), refs[d][:2], counts)
                    cols.update(_spread_cols(sp, prefix))
                    reps[(model, "mde", axis, d, v)] = sp.reps
                cols.update(n_points_set0=n0, n_points=n, ours=cols["pooled"],
                            diff=cols["pooled"] - rec["paper"],
                            status="ok" if np.isfinite(cols["pooled"]) else "--")
                records.append({**rec, **cols})
    return pd.DataFrame.from_records(records), reps


def _spread_cols(sp: Spread, prefix: str) -> dict:
    return {f"{prefix}set0": sp.set0, f"{prefix}pooled": sp.pooled, f"{prefix}ci_lo": sp.lo,
            f"{prefix}ci_hi": sp.hi, f"{prefix}defined_pct": 100.0 * sp.defined,
            f"{prefix}per_set": _fmt_values(sp.per_set)}


def response_points(cfg, run_dir: Path, task: str, model: str) -> pd.DataFrame | None:
    """Every grid rollout on an axis (all sets; failed ones flagged), for the response figures."""
    df = read_rollouts(run_dir, task, model)
    if df is None:
        return None
    grid = grid_rows(df)
    parts = []
    for axis in AXES:
        others = [f"z{j}" for j in AXES if j != axis]
        on = grid[(grid[others] == 0.0).all(axis=1)]
        if on[f"z{axis}"].nunique() > 1:
            parts.append(on.assign(axis=axis, z=on[f"z{axis}"]))
    return pd.concat(parts, ignore_index=True) if parts else None


# ------------------------------------------------------------------------- independent starts
def starts_frame(run_dir: Path, tasks) -> pd.DataFrame:
    """TSR with its Wilson 95% interval over independent starts: kind 'starts' (neutral z, one
    rollout per start) and 'grid_neutral' (the all-zero grid setting of each matched set)."""
    rows = []
    for task in tasks:
        for model in ROW_ORDER:
            df = read_rollouts(run_dir, task, model)
            if df is None:
                continue
            g = grid_rows(df)
            parts = {"starts": df[df["kind"] == "starts"],
                     "grid_neutral": g[(g[["z1", "z2", "z3"]] == 0.0).all(axis=1)]}
            for kind, part in parts.items():
                if not len(part):
                    continue
                k, n = int(part["success"].sum()), len(part)
                lo, hi = metrics.wilson(k, n)
                reasons = part.loc[~part["success"], "failure_reason"].value_counts()
                rows.append({"task": task, "model": model, "kind": kind, "n": n, "successes": k,
                             "tsr": 100.0 * k / n, "ci_lo": lo, "ci_hi": hi,
                             "failures": "; ".join(f"{c}x {r}" for r, c in reasons.items())})
    return pd.DataFrame(rows, columns=["task", "model", "kind", "n", "successes", "tsr", "ci_lo",
                                       "ci_hi", "failures"])


def starts_seeds_frame(run_dir: Path, extra_run_dirs, tasks) -> pd.DataFrame:
    """starts_frame of the main run, and where the other training seeds' run dirs have rolled out
    the independent starts: one row per seed (kind 'starts_seed<k>', its Wilson interval) and
    the pool over the seeds that have them (kind 'starts_pooled': every start of every seed, the
    interval a Student t over the per-seed TSRs, the seed as the cluster: metrics.seed_interval)."""
    main = starts_frame(run_dir, tasks)
    seeds = [(k, starts_frame(Path(d), tasks)) for k, d in enumerate(extra_run_dirs, 1)]
    seeds = [(k, f[f["kind"] == "starts"]) for k, f in seeds]
    if not any(len(f) for _, f in seeds):
        return main
    rows = []
    for _, r in main.iterrows():
        rows.append(r.to_dict())
        if r["kind"] != "starts":
            continue
        per = [r.to_dict()] + [dict(f[(f["task"] == r["task"]) & (f["model"] == r["model"])].iloc[0],
                                    kind=f"starts_seed{k}") for k, f in seeds
                               if len(f[(f["task"] == r["task"]) & (f["model"] == r["model"])])]
        rows += per[1:]
        if len(per) > 1:
            k, n = sum(p["successes"] for p in per), sum(p["n"] for p in per)
            lo, hi = metrics.seed_interval([p["tsr"] for p in per])
            rows.append({"task": r["task"], "model": r["model"], "kind": "starts_pooled", "n": n,
                         "successes": k, "tsr": 100.0 * k / n, "ci_lo": lo, "ci_hi": hi,
                         "failures": f"{len(per)} seeds: " + " / ".join(f"{p['tsr']:.0f}%" for p in per)})
    return pd.DataFrame(rows, columns=main.columns)


# ----------------------------------------------------------------------------- action chunking
def chunking_rows(df: pd.DataFrame | None, w: str, m: float = paper.EXP_WEIGHT_M,
                  kind: str = "chunking"):
    if df is None:
        return None
    rows = df[(df["kind"] == kind) & (df["weighting"] == w)]
    if "exp_m" in rows.columns:
        rows = rows[np.isclose(rows["exp_m"].astype(float), m)]
    return rows


def reached_switch(rows: pd.DataFrame) -> pd.Series:
    """Chunking trials that reached their switch: grasped, and the switch time inside the rollout."""
    if "switch_t_s" not in rows.columns:
        return pd.Series(False, index=rows.index)
    return rows["switch_t_s"].notna() & (rows["switch_t_s"] <= rows["duration_s"])


def chunking_frame(cfg, run_dir: Path | list[Path]) -> pd.DataFrame:
    """The paper's action-chunking table: TSR per (proposed model, weighting), Wilson 95%; and
    the TSR over the trials that reached the switch (`*_reached`; NaN where the records have no
    switch times), which speaks to the weighting: a trial that fails before it failed to grasp.
    run_dir: one run dir, or a list (other training seeds): their trials pooled."""
    dirs = _as_dirs(run_dir)
    records = []
    for model in PROPOSED:
        found = [f for f in (read_rollouts(d, "wiping", model) for d in dirs) if f is not None]
        df = pd.concat(found, ignore_index=True) if found else None
        for w in paper.WEIGHTINGS:
            pk, pn = paper.PAPER_CHUNKING[model][w]
            rows = chunking_rows(df, w)
            if rows is None or len(rows) == 0:
                if df is not None:
                    warn(cfg, f"wiping/{model}: no chunking rollouts with weighting {w!r}")
                rows, st = pd.DataFrame(columns=["success"]), "not run"
            else:
                st = "ok"
            k, n, pct = metrics.tsr(rows["success"].astype(bool))
            lo, hi = metrics.wilson(k, n)
            has_switch = st == "ok" and "switch_t_s" in rows.columns
            kr, nr, pr = metrics.tsr(rows.loc[reached_switch(rows), "success"].astype(bool)) \
                if has_switch else (0, 0, math.nan)
            lor, hir = metrics.wilson(kr, nr)
            ppct = 100.0 * pk / pn
            records.append({"task": "wiping", "model": model, "model_label": paper.MODEL_LABELS[model],
                            "weighting": w, "ours": pct, "ci_lo": lo, "ci_hi": hi, "paper": ppct,
                            "diff": pct - ppct, "k": k, "n": n, "paper_k": pk, "paper_n": pn,
                            "status": st, "k_reached": kr, "n_reached": nr, "tsr_reached": pr,
                            "ci_lo_reached": lor, "ci_hi_reached": hir})
    return pd.DataFrame.from_records(records)


def scheme_label(w: str, m: float) -> str:
    return f"w_i=exp(-{m:g}*i)" if w == "exp" else paper.WEIGHTING_LABELS[w]


FOLLOW = (("temporal", 2, "half_period_s", 2 * paper.WIPING_CYCLES), ("physical", 1, "tau4_min", 1))


def _follow_ratios(rows: pd.DataFrame, switched: pd.DataFrame, refs) -> dict[str, dict[int, float]]:
    """Per directive, trial -> how far the motion followed the switch: (change of the wiping
    half-period or of the tau4 minimum from before to after the switch) / (the change the
    reference line predicts between the two levels the switched trial commands; raw, x from z
    as commanded). `rows` are the switched trials or their no-switch controls, each divided by
    the prediction of the switched trial it repeats (the same trial number)."""
    out = {}
    by_trial = {int(p.trial): p for p in switched.itertuples()} if switched is not None else {}
    for d, axis, col, per in FOLLOW:
        out[d] = {}
        for r in rows.itertuples():
            src = by_trial.get(int(r.trial))
            if src is None or refs[d] is None:
                continue
            dz = getattr(src, f"z{axis}_after", math.nan) - getattr(src, f"z{axis}")
            if not np.isfinite(dz) or dz == 0:
                continue
            dx = dz / (paper.Z_LEVELS[-1] - paper.Z_LEVELS[0])  # raw: z as commanded
            expected = refs[d][0] * dx / per  # per half-cycle for the temporal feature
            observed = getattr(r, f"post_{col}", math.nan) - getattr(r, f"pre_{col}", math.nan)
            if np.isfinite(observed):
                out[d][int(r.trial)] = float(observed / expected)
    return out


def _follow(ratios: dict, control: dict | None) -> dict:
    """The 'followed' columns of one row: its own mean ratio and n; for a switched row with
    controls, the paired difference switched - control per trial (`*_paired_per_trial`, by trial
    number), its mean with a bootstrap 95% interval over trials, and n (`*_paired*`)."""
    out = {}
    for d, *_ in FOLLOW:
        vals = list(ratios[d].values())
        out[f"follow_{d}"] = float(np.mean(vals)) if vals else math.nan
        out[f"follow_{d}_n"] = len(vals)
        if control is None:
            continue
        trials = sorted(set(ratios[d]) & set(control[d]))
        diff = [ratios[d][t] - control[d][t] for t in trials]
        mean, lo, hi, n = metrics.trial_mean_interval(diff)
        out.update({f"follow_{d}_paired": mean, f"follow_{d}_paired_lo": lo,
                    f"follow_{d}_paired_hi": hi, f"follow_{d}_paired_n": n,
                    f"follow_{d}_paired_per_trial": " ".join(f"{t}:{v:.6g}"
                                                             for t, v in zip(trials, diff))})
    return out


def switch_frame(cfg, run_dir: Path) -> pd.DataFrame:
    """Per (proposed model, weighting scheme, switched | control): TSR with its Wilson interval,
    trials that reached the switch (grasped, and the switch time inside the rollout), failures
    before and after it, the command's oscillation (RMS of its second difference) over the trial
    and during steady wiping before / after the switch, the command jump around the switch, and
    'followed' (raw: x from z as commanded, as the MDE): each row's own, and on a switched row
    the paired difference from its no-switch controls, trial by trial, with its interval."""
    refs = read_reference_lines(cfg, run_dir, "wiping")
    records = []
    for model in PROPOSED:
        df = read_rollouts(run_dir, "wiping", model)
        for w, m in SWITCH_SCHEMES:
            switched = chunking_rows(df, w, m)
            ok = {kind: rows for kind in ("chunking", "chunking_control")
                  for rows in [chunking_rows(df, w, m, kind)]
                  if rows is not None and len(rows) and "switch_t_s" in rows.columns}
            ratios = {kind: _follow_ratios(rows, switched, refs) for kind, rows in ok.items()}
            for kind in ("chunking", "chunking_control"):
                rec = {"model": model, "model_label": paper.MODEL_LABELS[model], "weighting": w,
                       "exp_m": m if w == "exp" else math.nan, "scheme": scheme_label(w, m),
                       "control": kind == "chunking_control", "k": 0, "n": 0}
                if kind not in ok:
                    records.append({**rec, "status": "not run"})
                    continue
                rows = ok[kind]
                k, n, _ = metrics.tsr(rows["success"])
                lo, hi = metrics.wilson(k, n)
                reached = reached_switch(rows)
                fail = ~rows["success"]
                rec.update(k=k, n=n, ci_lo=lo, ci_hi=hi, status="ok",
                           reached_switch=int(reached.sum()),
                           failed_before_switch=int((fail & ~reached).sum()),
                           failed_after_switch=int((fail & reached).sum()),
                           failures_before=_reasons(rows[fail & ~reached]),
                           failures_after=_reasons(rows[fail & reached]))
                for col in ("cmd_osc_rad", "cmd_osc_pre_rad", "cmd_osc_post_rad",
                            "switch_jump_rad", "pre_switch_jump_rad"):
                    vals = rows[col].to_numpy(float) if col in rows.columns else np.array([np.nan])
                    rec[col] = float(np.nanmedian(vals)) if np.isfinite(vals).any() else math.nan
                control = ratios.get("chunking_control") if kind == "chunking" else None
                rec.update(_follow(ratios[kind], control))
                records.append(rec)
    return pd.DataFrame.from_records(records)


def _reasons(rows: pd.DataFrame) -> str:
    counts = rows["failure_reason"].value_counts()
    return "; ".join(f"{c}x {r}" for r, c in counts.items())


# ------------------------------------------------------------------------------ reference lines
def reference_frame(cfg, run_dir: Path, task: str) -> pd.DataFrame:
    refs = read_reference_lines(cfg, run_dir, task)
    records = []
    for d in table_directives(task):
        pa, pb = paper.REFERENCE_LINES[(task, d)]
        a, b, n = refs[d][:3] if refs[d] is not None else (math.nan, math.nan, 0)
        records.append({"task": task, "directive": d, "slope": a, "paper_slope": pa,
                        "slope_diff": a - pa, "slope_rel_pct": 100 * (a - pa) / abs(pa),
                        "intercept": b, "paper_intercept": pb, "intercept_diff": b - pb,
                        "intercept_rel_pct": 100 * (b - pb) / abs(pb), "n_trials": n,
                        "status": "ok" if refs[d] is not None else "not run"})
    return pd.DataFrame.from_records(records)


# ------------------------------------------------------------------------------------- seeds
def spread_frame(frames: list[pd.DataFrame], keys: list[str]) -> pd.DataFrame:
    """Mean, sample std, n and the values themselves (one per run dir, "nan" where the cell has
    none) of `ours` per cell over run dirs; mean/std/n skip cells without a value."""
    allf = pd.concat([f[keys + ["ours"]].assign(run=i) for i, f in enumerate(frames)], ignore_index=True)
    rows = []
    for key, g in allf.groupby(keys, sort=False, dropna=False):
        vals = g.sort_values("run")["ours"].to_numpy(float)
        ok = vals[np.isfinite(vals)]
        rows.append(dict(zip(keys, key), mean=ok.mean() if ok.size else math.nan,
                         std=ok.std(ddof=1) if ok.size > 1 else math.nan, n=int(ok.size),
                         run_dirs=len(frames), values=_fmt_values(vals)))
    return pd.DataFrame.from_records(rows)


def seeds_frame(frames: list[pd.DataFrame]) -> pd.DataFrame:
    """The results' cells over run dirs (training seeds), each run's value pooled over its
    matched sets (`ours`), so a seed whose set 0 has too few successes still counts."""
    return spread_frame(frames, ["task", "model", "model_label", "metric", "axis", "directive"])


def chunking_seeds_frame(frames: list[pd.DataFrame]) -> pd.DataFrame:
    return spread_frame(frames, ["model", "model_label", "weighting"])


# --------------------------------------------------------------------------------- tuned rows
TUNED_DIR = "tuned"  # the tuned rows' run dir, under the main run dir (scripts/tuned.py)
TUNED_RECORD = "tuned.json"  # checkpoints/<task>/<model>/tuned.json: the weights and the label
TUNED_COLUMN = "row_label"  # a tuned row's label in a frame (absent where no row is tuned)


def tuned_label(model: str, rec: dict) -> str:
    """The row label of a tuned model: the model and the weights the grid selected."""
    text = f"{paper.MODEL_LABELS[model]}, tuned β = {rec['beta']:g}"
    return text + (f", γ = {rec['gamma']:g}" if rec.get("gamma") is not None else "")


def read_tuned(tuned_dir: Path, task: str) -> dict[str, dict]:
    """model -> its tuned.json, for the models of `task` trained and rolled out under tuned_dir."""
    out = {}
    for model in ROW_ORDER:
        path = tuned_dir / "checkpoints" / task / model / TUNED_RECORD
        if path.exists() and (tuned_dir / "rollouts" / task / model / "rollouts.csv").exists():
            out[model] = read_json(path)
    return out


def only_tuned(frame: pd.DataFrame, tuned: dict[str, dict]) -> pd.DataFrame:
    """The rows of the tuned models of a frame read from the tuned run dir, each labelled."""
    f = frame[frame["model"].isin(list(tuned))].copy()
    f[TUNED_COLUMN] = [tuned[m]["label"] for m in f["model"]]
    f["tuned"] = True
    return f


def with_tuned(main: pd.DataFrame, tuned_rows: pd.DataFrame) -> pd.DataFrame:
    """A frame at the paper's weights followed by its tuned rows (TUNED_COLUMN '' for the paper's)."""
    if not len(tuned_rows):
        return main
    return pd.concat([main.assign(**{TUNED_COLUMN: "", "tuned": False}), tuned_rows], ignore_index=True)


def substitute_tuned(main: pd.DataFrame, tuned_rows: pd.DataFrame) -> pd.DataFrame:
    """The frame the tuned claims read: each tuned model's rows in place of its paper-weights rows."""
    keep = main[~main["model"].isin(set(tuned_rows["model"]))]
    return pd.concat([keep, tuned_rows.drop(columns=[TUNED_COLUMN, "tuned"])], ignore_index=True)


def add_tuned_rows(main: pd.DataFrame, of_tuned: pd.DataFrame, tuned: dict[str, dict[str, dict]]
                   ) -> pd.DataFrame:
    """A per-(task, model) frame of the main run with the tuned models' rows of `of_tuned` (the
    same frame read from the tuned run dir; tuned: task -> read_tuned) each placed right after its
    model's paper-weights row, in the tables' task and row order."""
    parts = [only_tuned(of_tuned[of_tuned["task"] == t], recs) for t, recs in tuned.items()
             if recs and len(of_tuned)]
    out = with_tuned(main, pd.concat(parts, ignore_index=True) if parts else main.iloc[:0])
    if len(out) == len(main):
        return out
    order = (out["task"].map(paper.TASKS.index) * len(ROW_ORDER) + out["model"].map(ROW_ORDER.index))
    return out.iloc[np.argsort(order.to_numpy(), kind="stable")].reset_index(drop=True)


def row_groups(frame: pd.DataFrame, models) -> list[tuple[str, pd.DataFrame]]:
    """(label, rows) per row group of a table: each model at the paper's weights, then its tuned
    row where it has one (TUNED_COLUMN, scripts/tuned.py)."""
    tuned = (frame[TUNED_COLUMN].fillna("") if TUNED_COLUMN in frame.columns
             else pd.Series("", index=frame.index))
    out = []
    for m in models:
        mine = frame["model"] == m
        out.append((paper.MODEL_LABELS[m], frame[mine & (tuned == "")]))
        out += [(lab, frame[mine & (tuned == lab)]) for lab in tuned[mine & (tuned != "")].unique()]
    return out


def label_of(r) -> str:
    """A row's model label: its tuned label where it has one, else the model's."""
    lab = r.get(TUNED_COLUMN, "")
    return lab if isinstance(lab, str) and lab else paper.MODEL_LABELS[r["model"]]


# ------------------------------------------------------------------------------ object offset
def offset_cost_frame(run_dir: Path, tasks) -> pd.DataFrame:
    """TSR of matched set 0 with its object offset and again at zero offset (same start pose)."""
    rows = []
    for task in tasks:
        for model in ROW_ORDER:
            df = read_rollouts(run_dir, task, model)
            if df is None or "zero_offset" not in df.columns:
                continue
            g = df[(df["kind"] == "grid") & (df["init_set"] == 0)]
            zero = g["zero_offset"].astype(bool)
            row = {"task": task, "model": model}
            for name, part in (("offset", g[~zero]), ("zero_offset", g[zero])):
                row.update({f"{name}_n": len(part), f"{name}_success": int(part["success"].sum()),
                            f"{name}_failures": _reasons(part[~part["success"]])})
            row["mean_offset_mm"] = round(float(np.hypot(g.loc[~zero, "object_dx_mm"],
                                                         g.loc[~zero, "object_dy_mm"]).mean()), 1)
            rows.append(row)
    return pd.DataFrame(rows)


def rollout_seeds(run_dir: Path, tasks) -> dict[str, list[int]]:
    seeds = {}
    for task in tasks:
        for model in ROW_ORDER:
            df = read_rollouts(run_dir, task, model)
            if df is not None and "seed" in df.columns:
                seeds[f"{task}/{model}"] = sorted(int(s) for s in df["seed"].dropna().unique())
    return seeds
