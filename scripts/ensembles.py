"""Prediction ensembles of independent trainings (beyond the paper, a diagnostic of issue 34's
"within 20 points"): does averaging the chunks of three trainings narrow the spread of what a
training achieves, where no choice of seed did (tables/seed_factors.md)?

The paper evaluates one network. Here K = 3 trained networks of one model run side by side: at
every 40 ms decision each predicts its chunk from the same state and z_cmd, the chunks are
averaged in raw state space, and eq. (WAC) and the controller go on as for one network
(`Ensemble`, a drop-in for common.learn.models.Policy in common.evaluate.rollout). It costs K
trainings and K decoder calls. Never adopted into the paper's tables.

The trainings are experiments/seed_factors.toml's, ACT and CVAE-LSTM on pick-and-place (the
person's demos, the cpu protocol, the evaluated weights): the 3 x 3 grid of weights seed m and
batch seed b trained on this machine, its thread twins (the diagonal again at 2 torch threads) and
its machine twins (the main run's committed weights of seeds 0-2, trained on another machine).

The reading, fixed in this file's first commit, before any ensemble rolled out:
- per model, the three ensembles of a Latin square over the grid, each with one training of every
  weights seed and of every batch seed: E0 = the diagonal {(0, 1), (1, 2), (2, 3)},
  E1 = {(0, 2), (1, 3), (2, 1)}, E2 = {(0, 3), (1, 1), (2, 2)}; and E0's twins: E0 from the
  thread twins, and E0 from the machine twins;
- each rolled out on the 50 development starts at neutral z (04_rollout.py --seed DEV_SEED0, as
  the seed_factors jobs; never the evaluation starts);
- "ensembles narrow the spread" for a model if the three Latin ensembles lie within WITHIN
  successes of one another (the issue's 20 points) and each of E0's twins differs from E0 by less
  than TWIN_DRAW (the seed_factors twins' reading); otherwise they do not;
- beyond the reading: the ensembles' mean successes against the mean of the 9 single trainings,
  and a check that a one-member ensemble repeats its training's committed record.
An extension, declared after ACT's E0-E2 and twins had rolled out (ACT did not meet the reading:
49 / 31 / 44, twins 48 and 50) and before any of its own rollouts: the orthogonal Latin square
F0 = {(0, 1), (1, 3), (2, 2)}, F1 = {(0, 2), (1, 1), (2, 3)}, F2 = {(0, 3), (1, 2), (2, 1)}, so that six
ensembles, no two alike, sample what an ensemble of three trainings gives. Read beside the single
trainings as tables/seed_factors.md reads them: the share of every 3 of the six ensembles whose
successes lie within WITHIN (the chance that three ensembles meet the issue's criterion), against
the same share over the 9 single trainings. It does not change the reading above.

A second extension, descriptive (no reading, no verdict), declared after the results above and
before its own rollouts: the main run's committed weights of seeds 0-2 of each of the four models,
rolled out on the same development starts one by one and as one ensemble (for ACT and CVAE-LSTM
that ensemble is E0_machine): does the average lift the proposed models as it lifts ACT?

A third extension, descriptive as the second (no reading, no verdict), declared after the
second's results (committed 7b88c2c and after) and before any of its own rollouts: the same on
wiping. The main run's committed wiping weights of seeds 0-2 of each of the four models, rolled out
on the 50 development starts one by one and as one ensemble (records `<model>_wiping_committed*`):
does the average lift wiping too, where CVAE-LSTM (Proposed)'s seeds spread the most
(tables/starts.md), and does it cut "eraser not grasped" as it cuts "block missed"?

Inputs:  PILOT/<task>_<model>_seed<m>_batch<b>[_threads2]/checkpoints/<task>/<model>/weights.pt
         MAIN/checkpoints/..., MAIN/seeds/seed<m>/checkpoints/... (the machine twins)
Outputs: PILOTS/ensembles/<model>_<ensemble>.csv (each ensemble's outcome per start: what the
         table reads, committed; a rerun skips the ensembles recorded unless --overwrite),
         PILOTS/ensembles/<model>_singles.csv (the single trainings' rollouts measured the same way
         from their traces, which are not committed),
         TABLES/ensembles.{md,csv}, TABLES/ensembles_summary.csv (per model: the reading's and the
         extension's figures), TABLES/ensembles_committed.csv (the second and third extensions)
Usage:   .venv/bin/python scripts/ensembles.py [--model act] [--task wiping] [--overwrite]
             [--table-only]
"""

from __future__ import annotations

import argparse
import functools
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from common import paper  # noqa: E402
from common.evaluate import metrics, results, tables  # noqa: E402
from common.evaluate.rollout import DEV_SEED0, run_batch, starts_specs  # noqa: E402
from common.io import StageError, check_at_least, load_script, run_stage, write_csv, write_text  # noqa: E402

TASK, MODELS = "pick_and_place", ("act", "cvae_lstm")
WITHIN, TWIN_DRAW = 10, 5  # successes of 50: the issue's 20 points; the twins' reading
LATIN = {"E0": ((0, 1), (1, 2), (2, 3)), "E1": ((0, 2), (1, 3), (2, 1)), "E2": ((0, 3), (1, 1), (2, 2))}
ORTHOGONAL = {"F0": ((0, 1), (1, 3), (2, 2)), "F1": ((0, 2), (1, 1), (2, 3)),
              "F2": ((0, 3), (1, 2), (2, 1))}  # the extension (docstring)
TWINS = {"E0_threads": "the thread twins of E0 (2 torch threads)",
         "E0_machine": "the machine twins of E0 (the main run's committed weights)"}
CHECK = "single_seed0_batch1"  # a one-member ensemble: must repeat the (0, 1) job's record
COMMITTED = ("committed_seed0", "committed_seed1", "committed_seed2", "committed")  # 2nd extension
COMMITTED_TASKS = {"pick_and_place": "", "wiping": "wiping_"}  # the 3rd: its records' name prefix
MISSED = {"pick_and_place": "block missed", "wiping": "eraser not grasped"}  # a grasp that missed
SINGLES = "singles"  # the nine single trainings' rollouts measured as the ensembles' (their traces)


class Ensemble:
    """K policies of one model and task as one: the mean of their raw predicted chunks."""

    def __init__(self, members: list):
        if not members:
            raise ValueError("an ensemble needs at least one member")
        first = members[0]
        for p in members[1:]:
            if (p.model_name, p.task, p.window, p.latent_dim) != (
                    first.model_name, first.task, first.window, first.latent_dim):
                raise ValueError("ensemble members must share model, task, window and latent size")
        self.members = members
        self.model_name, self.task = first.model_name, first.task
        self.window, self.latent_dim = first.window, first.latent_dim

    def predict(self, states: np.ndarray, z: np.ndarray) -> np.ndarray:
        if len(self.members) == 1:
            return self.members[0].predict(states, z)
        return np.mean([p.predict(states, z) for p in self.members], axis=0)


def committed_names(task: str) -> tuple[str, ...]:
    """The committed-seeds records of a task: seeds 0-2 alone, then the three as one."""
    return tuple(COMMITTED_TASKS[task] + n for n in COMMITTED)


def task_of(name: str) -> str:
    """The task an ensemble's name rolls out on (only the committed seeds' names carry one)."""
    return next((t for t, pre in COMMITTED_TASKS.items() if pre and name.startswith(pre)), TASK)


def member_keys(name: str) -> tuple:
    """The (weights seed, batch seed) pairs of an ensemble (its twins: those of E0)."""
    if name == CHECK:
        return ((0, 1),)
    return ORTHOGONAL[name] if name in ORTHOGONAL else LATIN[name if name in LATIN else "E0"]


def member_paths(pilot_dir: Path, main_dir: Path, model: str, name: str) -> list[Path]:
    task = task_of(name)
    name = name.removeprefix(COMMITTED_TASKS[task])

    def grid(m, b, suffix=""):
        return (pilot_dir / f"{TASK}_{model}_seed{m}_batch{b}{suffix}" / "checkpoints" / TASK / model
                / "weights.pt")
    if name in LATIN or name in ORTHOGONAL:
        return [grid(m, b) for m, b in member_keys(name)]
    if name == "E0_threads":
        return [grid(m, b, "_threads2") for m, b in LATIN["E0"]]
    def main_run(m):  # the main run's committed weights of seed m
        return results.weights_path(results.seed_run_dir(main_dir, m), task, model)
    if name == "E0_machine":
        return [main_run(m) for m, _ in LATIN["E0"]]
    if name == CHECK:
        return [grid(0, 1)]
    if name in COMMITTED:
        return [main_run(m) for m in ((0, 1, 2) if name == "committed" else (int(name[-1]),))]
    raise ValueError(f"unknown ensemble {name!r}")


@functools.cache
def _closing_scripts():
    """scripts/grasp_mechanism.py and scripts/leader_target.py, loaded once (closing() runs per
    rollout)."""
    return (load_script(ROOT / "scripts" / "grasp_mechanism.py", "grasp_mechanism"),
            load_script(ROOT / "scripts" / "leader_target.py", "leader_target"))


def closing(ep: dict) -> dict:
    """The first closing as scripts/grasp_mechanism.py and scripts/leader_target.py measure it: the
    hand's height above the block there (mm) and the finger command's 10-90% fall (ms); NaN where
    the hand never closed. ep: a rollout's episode (run_batch's, or its trace)."""
    mech, lt = _closing_scripts()
    t, cmd = np.asarray(ep["time_s"], float), np.asarray(ep["command"], float)
    n = min(len(t), len(cmd))  # the command of step i is what the follower tracks after t_i
    ep = {k: (v[:n] if np.ndim(v) and len(v) == len(t) else v) for k, v in ep.items()}
    c = mech.around_closing(t[:n], ep, cmd[:n, 7])
    if c is None:
        return dict(height_at_close_mm=np.nan, command_close_ms=np.nan)
    return dict(height_at_close_mm=round(float(c["height_at_close_mm"]), 3),
                command_close_ms=round(float(lt.close_ms(c["t"], c["q8_cmd"])), 1))


def grasp_row(ep: dict) -> dict:
    """The first grasp attempt (as 04_rollout.py's grasp_* columns) and closing(ep)."""
    from common.sim import tasks
    first = tasks.first_grasp_attempt(ep)
    return {**{f"grasp_{name}": round(float(first[k]), 3) for k, name in (
        ("t_s", "close_t_s"), ("jaw_mm", "jaw_mm"), ("across_mm", "across_mm"),
        ("along_hand_mm", "along_hand_mm"))}, "grasp_taken": bool(first["taken"]), **closing(ep)}


def roll_out(paths: list[Path], model: str, task: str = TASK) -> pd.DataFrame:
    from common.learn.models import load_policy
    policy = Ensemble([load_policy(p, device="cpu") for p in paths])
    if policy.task != task:
        raise StageError(f"{paths[0]} holds a {policy.task} policy, not {task}")
    rows = []
    for r in run_batch(task, policy, starts_specs(DEV_SEED0)):
        rows.append(dict(task=task, model=model, init_seed=r["spec"].seed,
                         success=not r["failure_reason"], failure_reason=r["failure_reason"],
                         duration_s=round(r["duration_s"], 3), **grasp_row(r["episode"])))
    return pd.DataFrame(rows)


def singles_record(pilot_dir: Path, model: str) -> pd.DataFrame | None:
    """The single trainings' rollouts measured as the ensembles' (from their traces, which only the
    machine that rolled them out has), or None where a trace is missing."""
    rows = []
    for (m, b), df in job_records(pilot_dir, model).items():
        folder = pilot_dir / f"{TASK}_{model}_seed{m}_batch{b}" / "rollouts" / TASK / model
        for r in df.itertuples():
            path = folder / r.trace
            if not path.exists():
                return None
            with np.load(path) as d:
                ep = {k: d[k] for k in d.files}
            rows.append(dict(task=TASK, model=model, weights_seed=m, batch_seed=b,
                             init_seed=r.init_seed, success=bool(r.success),
                             failure_reason=r.failure_reason if isinstance(r.failure_reason, str) else "",
                             **grasp_row(ep)))
    return pd.DataFrame(rows) if rows else None


def record_path(pilots: Path, model: str, name: str) -> Path:
    return pilots / f"{model}_{name}.csv"


def read_record(path: Path) -> pd.DataFrame | None:
    if not path.exists():
        return None
    df = pd.read_csv(path, dtype={"failure_reason": str})
    df["success"] = results.as_bool(df["success"])
    df["failure_reason"] = df["failure_reason"].fillna("")
    return df


def job_records(pilot_dir: Path, model: str) -> dict[tuple, pd.DataFrame]:
    """The single trainings' development-start records (the seed_factors jobs' rollouts.csv)."""
    out = {}
    for m in (0, 1, 2):
        for b in (1, 2, 3):
            df = results.read_rollouts(pilot_dir / f"{TASK}_{model}_seed{m}_batch{b}", TASK, model)
            if df is not None:
                out[m, b] = df[df["kind"] == "starts"]
    return out


def grasp_figures(frames: list[pd.DataFrame], prefix: str) -> dict:
    """Over these rollouts: how many, the "block missed" share, and medians at the first closing:
    the object's depth out of the palm (grasp_along_hand_mm; higher = the hand closed higher) and,
    where recorded, the hand's height above the block and the finger command's 10-90% fall."""
    if not frames or any("grasp_along_hand_mm" not in f.columns for f in frames):
        return {}
    df = pd.concat(frames)
    out = {f"{prefix}_rollouts": len(df),
           f"{prefix}_missed_share": float((df["failure_reason"] == "block missed").mean()),
           f"{prefix}_along_hand_mm": float(df["grasp_along_hand_mm"].median())}
    for col in ("height_at_close_mm", "command_close_ms"):
        if col in df.columns:
            out[f"{prefix}_{col}"] = float(df[col].median())
    return out


def table(pilots: Path, pilot_dir: Path) -> tuple[pd.DataFrame, pd.DataFrame, str]:
    rows, lines, summary = [], [], []
    for model in MODELS:
        records = job_records(pilot_dir, model)
        singles = {k: int(v["success"].sum()) for k, v in records.items()}
        got, frames = {}, {}
        for name in (*LATIN, *TWINS, *ORTHOGONAL, CHECK):
            df = read_record(record_path(pilots, model, name))
            if df is None:
                continue
            got[name], frames[name] = int(df["success"].sum()), df
            reasons = df.loc[~df["success"], "failure_reason"].value_counts()
            keys = member_keys(name)
            rows.append(dict(task=TASK, model=model, ensemble=name,
                             members=" ".join(f"({m}, {b})" for m, b in keys),
                             successes=got[name], n=len(df),
                             singles=(" ".join(str(singles.get(k, "--")) for k in keys)
                                      if name not in TWINS else "--"),
                             failures="; ".join(f"{k} {v}" for k, v in reasons.items())))
        label = paper.MODEL_LABELS[model]
        summ = dict(task=TASK, model=model, singles_n=len(singles),
                    singles_mean=float(np.mean(list(singles.values()))) if singles else np.nan,
                    singles_range=float(np.ptp(list(singles.values()))) if singles else np.nan,
                    within_singles=metrics.chance_within(list(singles.values()), WITHIN))
        if all(n in got for n in (*LATIN, *TWINS)):
            latin = [got[n] for n in LATIN]
            twin_gaps = [abs(got[n] - got["E0"]) for n in TWINS]
            ok = max(latin) - min(latin) <= WITHIN and max(twin_gaps) < TWIN_DRAW
            summ.update(latin_range=max(latin) - min(latin), latin_mean=float(np.mean(latin)),
                        twin_gap_max=max(twin_gaps),
                        verdict="ensembles narrow the spread" if ok else "ensembles do not narrow the spread")
            lines.append(
                f"- {label}: the Latin ensembles {' / '.join(map(str, latin))} (range "
                f"{max(latin) - min(latin)}, needs {WITHIN} or less), E0's twins "
                f"{' / '.join(str(got[n]) for n in TWINS)} against {got['E0']} (gaps "
                f"{' / '.join(map(str, twin_gaps))}, each needs under {TWIN_DRAW}): "
                f"**{summ['verdict']}**."
                + (f" Beyond the reading: the ensembles' mean {np.mean(latin):.1f} against the "
                   f"{len(singles)} single trainings' {summ['singles_mean']:.1f} (range "
                   f"{summ['singles_range']:.0f})." if singles else ""))
        else:
            lines.append(f"- {label}: {sum(n in got for n in (*LATIN, *TWINS))} of 5 ensembles "
                         f"rolled out: not read yet.")
        six = [got[n] for n in (*LATIN, *ORTHOGONAL) if n in got]
        if len(six) == 6:
            summ.update(six_mean=float(np.mean(six)), six_range=max(six) - min(six),
                        within_six=metrics.chance_within(six, WITHIN))
            lines.append(f"  - The extension (declared after the first reading, before its own "
                         f"rollouts): the six ensembles E0-E2, F0-F2 succeed "
                         f"{' / '.join(map(str, six))} (mean {summ['six_mean']:.1f}); every 3 of "
                         f"them lie within {WITHIN} in {summ['within_six']:.0%} of the triples, "
                         f"every 3 of the single trainings in {summ['within_singles']:.0%}.")
        single = read_record(record_path(pilots, model, SINGLES))
        summ.update(grasp_figures(list(records.values()) if single is None else [single], "singles"))
        summ.update(grasp_figures([frames[n] for n in (*LATIN, *ORTHOGONAL) if n in frames], "ensembles"))
        if "singles_along_hand_mm" in summ and "ensembles_along_hand_mm" in summ:
            lines.append(f"  - The first closing: \"block missed\" in "
                         f"{summ['singles_missed_share']:.0%} of the single trainings' "
                         f"{summ['singles_rollouts']} rollouts and {summ['ensembles_missed_share']:.0%} "
                         f"of the ensembles' {summ['ensembles_rollouts']}; the object sits "
                         f"{summ['singles_along_hand_mm']:.1f} and {summ['ensembles_along_hand_mm']:.1f}"
                         f" mm out of the palm there (medians; higher = the hand closed higher).")
        if "singles_command_close_ms" in summ and "ensembles_command_close_ms" in summ:
            lines.append(f"  - The hand is {summ['singles_height_at_close_mm']:.1f} and "
                         f"{summ['ensembles_height_at_close_mm']:.1f} mm above the block at the first"
                         f" closing, and the finger's command falls from 10% to 90% in "
                         f"{summ['singles_command_close_ms']:.0f} and "
                         f"{summ['ensembles_command_close_ms']:.0f} ms (medians, single trainings "
                         f"and ensembles; as tables/leader_target.md measures it).")
        if CHECK in got and (0, 1) in singles:
            summ["check_same"] = got[CHECK] == singles[0, 1]
            lines.append(f"  - Check, a one-member ensemble of (0, 1): {got[CHECK]} against its "
                         f"job's {singles[0, 1]}"
                         f" ({'the same' if summ['check_same'] else 'NOT the same'}).")
        summary.append(summ)
    frame = pd.DataFrame(rows)
    body = [[paper.MODEL_LABELS[r.model], r.ensemble, r.members, r.singles, f"{r.successes}/{r.n}",
             r.failures or "-"] for r in frame.itertuples()]
    text = tables.markdown(
        "Prediction ensembles of three trainings (beyond the paper): pick-and-place, the 50 "
        "development starts",
        ["model", "ensemble", "members (weights seed, batch seed)", "members' own successes",
         "ensemble's successes", "failures"], body,
        "Generated by scripts/ensembles.py from the trainings of experiments/seed_factors.toml "
        "(E0_threads: the members' 2-thread twins; E0_machine: the main run's committed weights of "
        "seeds 0-2; their members' own successes are in tables/seed_factors.md). Each decision "
        "averages the members' raw chunks, then eq. (WAC). Reading, "
        f"fixed first: ensembles narrow the spread if E0-E2 lie within {WITHIN} successes and each "
        f"twin less than {TWIN_DRAW} from E0.") + "\n" + "\n".join(lines) + "\n"
    return frame, pd.DataFrame(summary), text


def committed_table(pilots: Path) -> tuple[pd.DataFrame, str]:
    """The second and third extensions: each model's committed seeds alone and as one ensemble, on
    each task."""
    rows = []
    for task in COMMITTED_TASKS:
        for model in paper.MODELS:
            names = committed_names(task)
            recs = [read_record(record_path(pilots, model, n)) for n in names]
            if any(v is None for v in recs):
                continue
            *alone, ens = recs
            singles = [int(r["success"].sum()) for r in alone]
            single_frames = pd.concat(alone)
            reasons = ens.loc[~ens["success"], "failure_reason"].value_counts()
            rows.append(dict(task=task, model=model, seeds=" ".join(map(str, singles)),
                             seeds_mean=float(np.mean(singles)), ensemble=int(ens["success"].sum()),
                             n=len(ens),
                             seeds_missed_share=float((single_frames["failure_reason"] == MISSED[task]).mean()),
                             ensemble_missed_share=float((ens["failure_reason"] == MISSED[task]).mean()),
                             failures="; ".join(f"{k} {v}" for k, v in reasons.items())))
    frame = pd.DataFrame(rows)
    if frame.empty:
        return frame, ""
    body = [[r.task, paper.MODEL_LABELS[r.model], r.seeds.replace(" ", " / "), f"{r.seeds_mean:.1f}",
             f"{r.ensemble}/{r.n}", f"{r.seeds_missed_share:.0%} / {r.ensemble_missed_share:.0%}",
             r.failures or "-"] for r in frame.itertuples()]
    return frame, tables.markdown(
        "The main run's committed weights of seeds 0-2, alone and as one ensemble (beyond the "
        "paper; descriptive): the 50 development starts",
        ["task", "model", "seeds 0 / 1 / 2 alone", "their mean", "the three as one ensemble",
         "the grasp missed: alone / ensemble", "the ensemble's failures"], body,
        "The second (pick-and-place) and third (wiping) extensions of scripts/ensembles.py, each "
        "declared before its own rollouts; no reading. The grasp missed: \"block missed\" "
        "(pick-and-place), \"eraser not grasped\" (wiping). On pick-and-place the ensemble of ACT "
        "and of CVAE-LSTM is E0_machine.")


def record(args, model: str, name: str, missing_hint: str) -> None:
    """Roll one ensemble out and write its record, unless it is recorded (and not --overwrite) or
    a member's weights are missing (then it is skipped with a message; the others go on, and the
    table says what is not read yet)."""
    out = record_path(args.pilots, model, name)
    if out.exists() and not args.overwrite:
        return
    paths = member_paths(args.pilot_dir, args.main_run_dir, model, name)
    missing = [str(p) for p in paths if not p.exists()]
    if missing:
        print(f"ensembles {model} {name}: skipped, {missing_hint}: {', '.join(missing)}", flush=True)
        return
    t0 = time.perf_counter()
    df = roll_out(paths, model, task_of(name))
    write_csv(out, df)
    print(f"ensembles {model} {name}: {int(df['success'].sum())}/{len(df)} in "
          f"{time.perf_counter() - t0:.0f} s", flush=True)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", action="append", choices=paper.MODELS,
                    help="models to roll out (default: all; the grid's ensembles only for "
                         f"{', '.join(MODELS)})")
    ap.add_argument("--task", action="append", choices=list(COMMITTED_TASKS),
                    help="tasks of the committed seeds' ensembles (default: both; the grid's are "
                         f"{TASK} only)")
    ap.add_argument("--pilot-dir", type=Path, default=Path("results/cpu/pilots/seed_factors"))
    ap.add_argument("--main-run-dir", type=Path, default=Path("results/cpu"))
    ap.add_argument("--pilots", type=Path, default=Path("results/cpu/pilots/ensembles"))
    ap.add_argument("--tables", type=Path, default=Path("results/cpu/tables"))
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--overwrite", action="store_true")
    ap.add_argument("--table-only", action="store_true", help="tabulate the records, roll nothing out")
    args = ap.parse_args(argv)
    check_at_least(args, 1, "threads")
    import torch
    torch.set_num_threads(args.threads)
    if not args.table_only:
        for task in args.task or COMMITTED_TASKS:
            for model in args.model or paper.MODELS:
                for name in committed_names(task):
                    record(args, model, name, "the main run's weights missing")
        for model in [m for m in (args.model or MODELS) if m in MODELS and TASK in (args.task or [TASK])]:
            out = record_path(args.pilots, model, SINGLES)
            if args.overwrite or not out.exists():
                df = singles_record(args.pilot_dir, model)
                if df is None:
                    print(f"ensembles {model} singles: the single trainings' traces are not all "
                          f"here, not measured", flush=True)
                else:
                    write_csv(out, df)
            for name in (CHECK, *LATIN, *TWINS, *ORTHOGONAL):
                record(args, model, name, "weights missing (run scripts/sweep.py seed_factors)")
    frame, summary, text = table(args.pilots, args.pilot_dir)
    if frame.empty:
        raise StageError(f"no ensemble recorded under {args.pilots}")
    write_csv(args.tables / "ensembles.csv", frame)
    write_csv(args.tables / "ensembles_summary.csv", summary)
    committed, committed_text = committed_table(args.pilots)
    if not committed.empty:
        write_csv(args.tables / "ensembles_committed.csv", committed)
        text += "\n" + committed_text
    write_text(args.tables / "ensembles.md", text)
    print(text)


if __name__ == "__main__":
    run_stage(main)
