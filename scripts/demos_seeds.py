"""The demonstrations study over three training seeds (experiments/demos_seeds.toml; issue 34 item 5):
each case's TSR per seed and pooled over the seeds, and the study's contrasts with the seed as the
unit.

Each job collects one case's demos (the operator's habits as the case sets them), trains one model
with one seed at the cpu budget on the evaluated weights (paper.EVALUATED_ARM) and rolls out the 50
development starts at neutral z (rollout.START_SPLITS["dev"]; no committed table reads them). Here:
- one row per (case, model): successes per seed, the TSR pooled over the seeds with its Student t
  interval over the seeds' TSRs (metrics.seed_interval), and the failures by reason;
- one row per contrast, a difference of pooled TSRs in points: person - base (ACT, CVAE-LSTM), and
  person - person_no_<habit> (ACT: what leaving that habit out costs), and the pilot variant
  person_leader_target - person (ACT, CVAE-LSTM: the leader's states as the target, 03_train.py
  --target leader, on the person's demos), and person_demos8(_6400) - person (ACT, CVAE-LSTM:
  twice the demos at the same steps or the same epochs, the third lever on the seed spread, with
  its rule's lines). Its interval is a Student t
  over the per-seed differences (the seeds pair the cases: seed k of either case starts training
  from the same initial weights, on other demos or with another target); a contrast "holds" where
  that interval excludes 0.
Every job found is counted, whatever its result; a (case, model) with fewer than 3 finished seeds
is marked.

Inputs:  DIR/<case>/<task>_<model>_seed<k>/rollouts/<task>/<model>/rollouts.csv (04_rollout.py)
Outputs: TABLES/demos_seeds.{md,csv}, TABLES/demos_seeds_contrasts.csv, TABLES/demos_seeds_confirm.csv
         (the dropout rule's confirmation jobs, experiments/dropout_confirm.toml, once any ran),
         TABLES/noise_confirm.csv (experiments/noise_confirm.toml's jobs, once any ran),
         TABLES/paper_protocol.csv (experiments/paper_protocol.toml's jobs, once any ran)
Usage:   .venv/bin/python scripts/sweep.py demos_seeds
         .venv/bin/python scripts/demos_seeds.py [--run-dir results/cpu/pilots/demos_seeds]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from common import paper, sweep  # noqa: E402
from common.evaluate import metrics, results, tables  # noqa: E402
from common.evaluate.rollout import START_SPLIT_WORDS, START_SPLITS, starts_specs  # noqa: E402
from common.io import StageError, last_validation, run_stage, write_csv, write_text  # noqa: E402

EXPERIMENT = "demos_seeds"
# (label, model, minuend case, subtrahend case): person's habits against the clean operator, and
# what each habit left out costs.
CONTRASTS = [(f"person - base, {paper.MODEL_LABELS[m]}", m, "person", "base")
             for m in ("act", "cvae_lstm")] + [
    (f"person - person_no_{h}, ACT", "act", "person", f"person_no_{h}")
    for h in ("settle", "noise", "timing")] + [
    (f"person_leader_target - person, {paper.MODEL_LABELS[m]}", m, "person_leader_target", "person")
    for m in ("act", "cvae_lstm")] + [
    (f"{c} - person, {paper.MODEL_LABELS[m]}", m, c, "person")
    for c in ("person_demos8", "person_demos8_6400") for m in ("act", "cvae_lstm")] + [
    ("person_batch256 - person, ACT", "act", "person_batch256", "person"),
    ("person_batch256 - person, CVAE-LSTM", "cvae_lstm", "person_batch256", "person"),
    ("person_hidden256 - person, CVAE-LSTM", "cvae_lstm", "person_hidden256", "person"),
    ("person_dropout01 - person, ACT", "act", "person_dropout01", "person"),
    ("person_dropout01 - person, ACT (Proposed)", "act_proposed", "person_dropout01", "person")]
# The rules of the levers these jobs measure, each fixed before its jobs ran, each against the
# committed setting (case person: 36 demos, batch 64, 3200 steps) by the step budget's test
# (metrics.lever_test) at seeds 0-2: twice the demos at the same steps (N8) or at the same epochs
# (N8E; paper.CHOICES "demos_per_combination", ACT and CVAE-LSTM), and the paper's batch of 256
# (P256; paper.CHOICES "step_budget", ACT only, the gain halved with the rollouts), and the original
# ACT's dropout of 0.1 (D01; paper.CHOICES "act_dropout", ACT only, the same test as P256's).
# name -> (case, what it is, CHOICES key, what stays, models, gain)
RULE_BASE, RULE_SEEDS = "person", (0, 1, 2)
RULE_CANDIDATES = {
    "N8": ("person_demos8", "8 demos per combination, 3200 steps", "demos_per_combination",
           "N4 (4 demos per combination, 3200 steps: the committed data)", ("act", "cvae_lstm"),
           metrics.LEVER_GAIN),
    "N8E": ("person_demos8_6400", "8 demos per combination, 6400 steps", "demos_per_combination",
            "N4 (4 demos per combination, 3200 steps: the committed data)", ("act", "cvae_lstm"),
            metrics.LEVER_GAIN),
    "P256": ("person_batch256", "batch 256, 3200 steps", "step_budget",
             "B1 (batch 64, the committed protocol)", ("act",), metrics.LEVER_GAIN // 2),
    "D01": ("person_dropout01", "ACT's dropout 0.1", "act_dropout",
            "B1 (ACT without dropout, the committed cpu setting)", ("act",), metrics.LEVER_GAIN // 2),
    # the rule's declared second step once D01 passed: ACT (Proposed), measured the same way
    "D01P": ("person_dropout01", "ACT (Proposed)'s dropout 0.1", "act_dropout",
             "B1 (ACT (Proposed) without dropout, the committed cpu setting)", ("act_proposed",),
             metrics.LEVER_GAIN // 2),
}
# The dropout rule's confirmation (paper.CHOICES "act_dropout"; experiments/dropout_confirm.toml):
# ACT (Proposed) at fresh seeds, B1 and D01 both trained here; (b) also holds within 10 successes.
CONFIRM_EXPERIMENT, CONFIRM_SEEDS, CONFIRM_MODELS = "dropout_confirm", (3, 4, 5), ("act_proposed",)
CONFIRM_BASE, CONFIRM_CASE, CONFIRM_WITHIN = "b1", "dropout01", 10
# Is the gradient noise what spreads ACT's seeds? (experiments/noise_confirm.toml, its reading fixed
# before its jobs ran): ACT at the fresh seeds 3-5 with the paper's batch of 256 or a tenth of its lr,
# against B1's ACT at the same seeds (dropout_confirm's case b1). A case's reading holds when its
# seeds lie within NOISE_WITHIN successes and its pooled successes are at least B1's less
# NOISE_MARGIN (a narrowing at a lower TSR can be a floor).
NOISE_EXPERIMENT, NOISE_SEEDS, NOISE_MODEL = "noise_confirm", (3, 4, 5), "act"
NOISE_CASES = {"batch256": "the paper's batch of 256",
               "lr1e4": "a tenth of the paper's lr, 1e-4 (beyond the paper)"}
NOISE_WITHIN, NOISE_MARGIN = 10, 10
NOISE_CONTROL = "b1_here"  # B1 retrained here and evaluated in float64: descriptive, outside the reading
# The paper's own protocol over six seeds (experiments/paper_protocol.toml, its reading fixed before
# its jobs ran): ACT at batch 256 with dropout 0.1, seeds 0-5. It holds when the share of every 3 of
# its six trainings within metrics.SEEDS_WITHIN_PTS is at least PROTOCOL_SHARE AND its TSR pooled over
# the six is at least the committed setting's six (the demos study's person at seeds 0-2 with
# dropout_confirm's b1 at 3-5, levers.md's six_committed row) less PROTOCOL_MARGIN points.
PROTOCOL_EXPERIMENT, PROTOCOL_CASE, PROTOCOL_MODEL = "paper_protocol", "paper", "act"
PROTOCOL_SEEDS = (0, 1, 2, 3, 4, 5)
PROTOCOL_SHARE, PROTOCOL_MARGIN = 0.9, 10.0
# The same protocol for ACT (Proposed) at seeds 0-2 (experiments/paper_protocol_proposed.toml, its
# reading fixed before its jobs ran): it holds when the three trainings lie within
# metrics.SEEDS_WITHIN_PTS AND their pooled TSR is at least the committed setting's seeds 0-2 (the
# demos study's person case) less PROTOCOL_MARGIN points.
PROPOSED_EXPERIMENT, PROPOSED_MODEL, PROPOSED_SEEDS = "paper_protocol_proposed", "act_proposed", (0, 1, 2)
# Two of the paper's sizes for CVAE-LSTM (experiments/demos_seeds.toml, each case added with its
# reading before its jobs ran; descriptive, the batch's outside P256's rule, which reads ACT): a
# case's reading holds when its successes pooled over seeds 0-2 are at least the person case's
# CVAE-LSTM's plus metrics.LEVER_GAIN // 2 AND its three seeds lie within metrics.SEEDS_WITHIN_PTS.
LSTM_MODEL = "cvae_lstm"
LSTM_CASES = {"person_batch256": "the paper's batch of 256", "person_hidden256": "the paper's hidden size of 256"}


def job_successes(run_dir: Path, experiment: str = EXPERIMENT, val_rec: bool = False, split: str = "dev",
                  subdir: str = "") -> pd.DataFrame:
    """One row per finished job: case, task, model, seed, successes, rollouts, failures by reason
    (and, with val_rec, the training's last validation L_rec from its log.jsonl). The rollouts are
    the job's (under <job>/<subdir>/rollouts where subdir is given) on the `split` starts."""
    _, jobs = sweep.load_experiment(experiment, {"run_dir": str(run_dir)})
    split_starts = {s.seed for s in starts_specs(START_SPLITS[split])}
    rows = []
    for job in jobs:
        p = job.params
        where = job.job_dir / subdir if subdir else job.job_dir
        df = results.read_rollouts(where, p["task"], p["model"])
        df = None if df is None else df[df["kind"] == "starts"]
        if df is None or df.empty:
            continue
        if set(df["seed"]) - split_starts:
            raise StageError(f"{where}: starts that are not the {START_SPLIT_WORDS[split]} starts")
        reasons = df.loc[~df["success"], "failure_reason"].value_counts()
        row = dict(case=p["case"], task=p["task"], model=p["model"], seed=int(p["seed"]),
                   successes=int(df["success"].sum()), n=len(df),
                   failures="; ".join(f"{k} {v}" for k, v in reasons.items()))
        if val_rec:
            log = job.job_dir / "checkpoints" / p["task"] / p["model"] / "log.jsonl"
            row["val_rec"] = float(last_validation(log)["rec"])
        rows.append(row)
    return pd.DataFrame(rows, columns=["case", "task", "model", "seed", "successes", "n", "failures"]
                        + (["val_rec"] if val_rec else []))


def pooled(per_job: pd.DataFrame) -> pd.DataFrame:
    """One row per (case, task, model): per-seed successes, pooled TSR and its seed interval."""
    out = []
    for (case, task, model), g in per_job.groupby(["case", "task", "model"], sort=False):
        g = g.sort_values("seed")
        tsr = 100.0 * g["successes"] / g["n"]
        lo, hi = metrics.seed_interval(tsr)
        out.append(dict(case=case, task=task, model=model, seeds=len(g),
                        per_seed=" / ".join(f"{s}/{n}" for s, n in zip(g["successes"], g["n"])),
                        tsr=float(tsr.mean()), lo=lo, hi=hi, failures=" | ".join(g["failures"])))
    return pd.DataFrame(out)


def contrasts(per_job: pd.DataFrame) -> pd.DataFrame:
    rows = []
    for label, model, a, b in CONTRASTS:
        sel = per_job[per_job["model"] == model]
        A = sel[sel["case"] == a].set_index("seed")
        B = sel[sel["case"] == b].set_index("seed")
        seeds = sorted(set(A.index) & set(B.index))
        if not seeds:
            continue
        d = [100.0 * (A.at[s, "successes"] / A.at[s, "n"] - B.at[s, "successes"] / B.at[s, "n"])
             for s in seeds]
        mean = float(np.mean(d))
        lo, hi = metrics.t_interval(d)  # a difference: not clipped as a TSR would be
        verdict = ("too few seeds" if len(d) < 2 else "holds" if lo > 0 or hi < 0
                   else "not supported either way")
        rows.append(dict(contrast=label, key=f"{a}-{b}_{model}", model=model, seeds=len(d),
                         per_seed=" / ".join(f"{x:+.0f}" for x in d), diff_pts=mean, lo=lo, hi=hi,
                         verdict=verdict))
    return pd.DataFrame(rows)


def lever_inputs(per_job: pd.DataFrame, base_case: str, case: str, models, seeds) -> tuple:
    """A lever rule's rows: (the base's, the candidate's, how many each needs)."""
    sel = per_job[per_job["model"].isin(models) & per_job["seed"].isin(seeds)]
    return sel[sel["case"] == base_case], sel[sel["case"] == case], len(models) * len(seeds)


def per_model(rows: pd.DataFrame) -> dict:
    """{model: its seeds' successes}, what metrics.lever_test reads."""
    return {m: list(x) for m, x in rows.groupby("model")["successes"]}


def seed_counts(rows: pd.DataFrame) -> list[int]:
    """One model's successes, seed by seed."""
    return [int(x) for x in rows.sort_values("seed")["successes"]]


def counts_text(counts: list[int]) -> str:
    """Seed-by-seed successes as the rule lines print them, "15 / 15 / 20"."""
    return " / ".join(map(str, counts))


def lever_rule(per_job: pd.DataFrame, candidate: str) -> str:
    """The line that applies one lever's rule, or says which of its trainings are missing."""
    case, label, key, stays, models, gain = RULE_CANDIDATES[candidate]
    base, cand, need = lever_inputs(per_job, RULE_BASE, case, models, RULE_SEEDS)
    head = f"**Rule (paper.CHOICES \"{key}\"), {candidate}"
    if len(base) < need or len(cand) < need:
        return (f"{head}: not applied yet** (trainings rolled out: {stays.split(' ')[0]} "
                f"{len(base)}/{need}, {candidate} {len(cand)}/{need}).")
    t = metrics.lever_test(per_model(base), per_model(cand), gain=gain)
    verdict = (f"{candidate} ({label}) passes" if t.adopt else f"{stays} stays against {candidate} ({label})")
    return (f"{head}: {verdict}.** "
            f"{', '.join(paper.MODEL_LABELS[m] for m in models)} on pick-and-place, seeds "
            f"{', '.join(map(str, RULE_SEEDS))}, 50 development starts each: "
            f"{t.why(int(base['n'].sum()))}.")


def confirm_rule(per_job: pd.DataFrame) -> str:
    """The dropout rule's confirmation line, or which of its trainings are missing."""
    base, cand, need = lever_inputs(per_job, CONFIRM_BASE, CONFIRM_CASE, CONFIRM_MODELS, CONFIRM_SEEDS)
    head = "**Rule (paper.CHOICES \"act_dropout\"), confirmation D01C at fresh seeds"
    if len(base) < need or len(cand) < need:
        return f"{head}: not applied yet** (trainings rolled out: B1 {len(base)}/{need}, D01 {len(cand)}/{need})."
    t = metrics.lever_test(per_model(base), per_model(cand), gain=metrics.LEVER_GAIN // 2,
                           within=CONFIRM_WITHIN)
    verdict = ("D01 (dropout 0.1) passes: adopted for both ACT models" if t.adopt else
               "B1 (no dropout, the committed cpu setting) stays")
    return (f"{head}: {verdict}.** {', '.join(paper.MODEL_LABELS[m] for m in CONFIRM_MODELS)} on "
            f"pick-and-place, seeds {', '.join(map(str, CONFIRM_SEEDS))} (B1 {counts_text(seed_counts(base))}, "
            f"D01 {counts_text(seed_counts(cand))}; both trained here), 50 development starts each: "
            f"{t.why(int(base['n'].sum()))}.")


def confirm_outside(per_job: pd.DataFrame) -> tuple[str, ...]:
    """One descriptive line per other model of the confirmation's experiment (outside its rule):
    each case's successes per seed, once every seed of both cases is in."""
    lines = []
    for model in sorted(set(per_job["model"]) - set(CONFIRM_MODELS)):
        base, cand, need = lever_inputs(per_job, CONFIRM_BASE, CONFIRM_CASE, (model,), CONFIRM_SEEDS)
        if len(base) < need or len(cand) < need:
            continue
        b1, d01 = seed_counts(base), seed_counts(cand)
        lines.append(f"Beyond the confirmation's rule (descriptive, declared before its jobs): "
                     f"{paper.MODEL_LABELS[model]} at seeds {', '.join(map(str, CONFIRM_SEEDS))}, "
                     f"B1 {counts_text(b1)} (range {max(b1) - min(b1)}), D01 {counts_text(d01)} "
                     f"(range {max(d01) - min(d01)}), both trained here.")
    return tuple(lines)


def noise_reading(noise: pd.DataFrame, confirm: pd.DataFrame) -> tuple[str, ...]:
    """One line per case of experiments/noise_confirm.toml: its reading against B1 at the same
    seeds, or which of its trainings are missing; and the control case on wiping, where it ran."""
    base, _, need = lever_inputs(confirm, CONFIRM_BASE, CONFIRM_BASE, (NOISE_MODEL,), NOISE_SEEDS)
    lines, wiping = [], noise[noise["task"] == "wiping"]
    noise = noise[noise["task"] == "pick_and_place"]
    for case, label in NOISE_CASES.items():
        _, cand, _ = lever_inputs(noise, case, case, (NOISE_MODEL,), NOISE_SEEDS)
        head = (f"**Is the gradient noise what spreads ACT's seeds? {label.capitalize()} "
                f"(experiments/{NOISE_EXPERIMENT}.toml, descriptive)")
        if len(base) < need or len(cand) < need:
            lines.append(f"{head}: not read yet** (trainings rolled out: B1 {len(base)}/{need}, "
                         f"{case} {len(cand)}/{need}).")
            continue
        b, c = seed_counts(base), seed_counts(cand)
        narrow, level = max(c) - min(c) <= NOISE_WITHIN, sum(c) >= sum(b) - NOISE_MARGIN
        val = (f"; validation L_rec {' / '.join(f'{v:.3f}' for v in cand.sort_values('seed')['val_rec'])}"
               if "val_rec" in cand else "")
        lines.append(
            f"{head}: the reading {'holds' if narrow and level else 'does not hold'}.** "
            f"{paper.MODEL_LABELS[NOISE_MODEL]} on pick-and-place, seeds "
            f"{', '.join(map(str, NOISE_SEEDS))}, 50 development starts each: {counts_text(c)} "
            f"(range {max(c) - min(c)}: {'' if narrow else 'not '}within {NOISE_WITHIN}), "
            f"{sum(c)} of {int(cand['n'].sum())} successes against B1's {sum(b)} ({counts_text(b)}; "
            f"at least {sum(b) - NOISE_MARGIN} needed: {'met' if level else 'not met'}){val}.")
    _, here, _ = lever_inputs(noise, NOISE_CONTROL, NOISE_CONTROL, (NOISE_MODEL,), NOISE_SEEDS)
    if len(here) == need:
        h = seed_counts(here)
        lines.append(f"Beside it (descriptive, declared before its jobs): B1 retrained here and evaluated "
                     f"in float64 (case {NOISE_CONTROL}) succeeds {counts_text(h)} times (range "
                     f"{max(h) - min(h)}), {sum(h)} of {int(here['n'].sum())}.")
    for model in [m for m in paper.MODELS if m != NOISE_MODEL]:  # the case extended to every model
        _, other, _ = lever_inputs(noise, NOISE_CONTROL, NOISE_CONTROL, (model,), NOISE_SEEDS)
        if len(other) == len(NOISE_SEEDS):
            h = seed_counts(other)
            lines.append(f"{paper.MODEL_LABELS[model]} in the same case (descriptive, declared before its "
                         f"jobs): {counts_text(h)} (range {max(h) - min(h)}), {sum(h)} of {int(other['n'].sum())}.")
    done = []  # the case on wiping (declared before its jobs), each model whose seeds all ran
    for model in paper.MODELS:
        _, other, _ = lever_inputs(wiping, NOISE_CONTROL, NOISE_CONTROL, (model,), NOISE_SEEDS)
        if len(other) == len(NOISE_SEEDS):
            h = seed_counts(other)
            done.append(f"{paper.MODEL_LABELS[model]} {counts_text(h)} (range {max(h) - min(h)})")
    if done:
        lines.append(f"The same case on wiping (descriptive, declared before its jobs), 50 development "
                     f"starts of wiping each, seeds {', '.join(map(str, NOISE_SEEDS))}: " + "; ".join(done) + ".")
    return tuple(lines)


def six_committed(per_job: pd.DataFrame, confirm: pd.DataFrame) -> pd.DataFrame:
    """ACT's six trainings of the committed setting: the demos study's person at seeds 0-2 and
    dropout_confirm's b1 at the fresh seeds 3-5 (levers.md's six_committed row)."""
    first, _, _ = lever_inputs(per_job, RULE_BASE, RULE_BASE, (PROTOCOL_MODEL,), RULE_SEEDS)
    fresh, _, _ = lever_inputs(confirm, CONFIRM_BASE, CONFIRM_BASE, (PROTOCOL_MODEL,), CONFIRM_SEEDS)
    return pd.concat([first, fresh])


def protocol_not_read(head: str, cand: pd.DataFrame, committed: pd.DataFrame, need: int,
                      names: tuple[str, str] = ("the paper's protocol", "the committed setting")) -> str:
    """The line of a descriptive reading while its or its reference's trainings are missing
    (names: what each is called in it), else ""."""
    if len(cand) < need or len(committed) < need:
        return (f"{head}: not read yet** (trainings rolled out: {names[0]} {len(cand)}/{need}, "
                f"{names[1]} {len(committed)}/{need}).")
    return ""


def by_seed(rows: pd.DataFrame) -> tuple[pd.DataFrame, np.ndarray]:
    """One model's trainings sorted by seed, and their TSRs (%)."""
    rows = rows.sort_values("seed")
    return rows, 100.0 * (rows["successes"] / rows["n"]).to_numpy()


def protocol_reading(protocol: pd.DataFrame, committed: pd.DataFrame) -> str:
    """experiments/paper_protocol.toml's reading over its six trainings against the committed
    setting's six, or which of the trainings are missing."""
    _, cand, need = lever_inputs(protocol, PROTOCOL_CASE, PROTOCOL_CASE, (PROTOCOL_MODEL,), PROTOCOL_SEEDS)
    head = (f"**Does the paper's protocol (batch 256, dropout 0.1) bring ACT's seeds together? "
            f"(experiments/{PROTOCOL_EXPERIMENT}.toml, descriptive)")
    missing = protocol_not_read(head, cand, committed, need)
    if missing:
        return missing
    (cand, c), (committed, b) = by_seed(cand), by_seed(committed)
    share = metrics.chance_within(c, metrics.SEEDS_WITHIN_PTS)
    need_tsr = b.mean() - PROTOCOL_MARGIN
    narrow, level = share >= PROTOCOL_SHARE, c.mean() >= need_tsr - 1e-9
    return (f"{head}: the reading {'holds' if narrow and level else 'does not hold'}.** "
            f"{paper.MODEL_LABELS[PROTOCOL_MODEL]} on pick-and-place, seeds "
            f"{', '.join(map(str, PROTOCOL_SEEDS))}, 50 development starts each: "
            f"{counts_text(seed_counts(cand))} (range {c.max() - c.min():.0f} points; the share of every 3 "
            f"within {metrics.SEEDS_WITHIN_PTS:.0f} points {share:.2f}, at least {PROTOCOL_SHARE} needed: "
            f"{'met' if narrow else 'not met'}), pooled TSR {c.mean():.1f}% against the committed setting's "
            f"six, {b.mean():.1f}% ({counts_text(seed_counts(committed))}; at least {need_tsr:.1f}% needed: "
            f"{'met' if level else 'not met'}); validation L_rec "
            f"{' / '.join(f'{v:.3f}' for v in cand['val_rec'])}.")


def proposed_protocol_reading(protocol: pd.DataFrame, per_job: pd.DataFrame) -> str:
    """experiments/paper_protocol_proposed.toml's reading over its three trainings against the
    committed setting's (the demos study's person case) at the same seeds, or what is missing."""
    _, cand, need = lever_inputs(protocol, PROTOCOL_CASE, PROTOCOL_CASE, (PROPOSED_MODEL,), PROPOSED_SEEDS)
    committed, _, _ = lever_inputs(per_job, RULE_BASE, RULE_BASE, (PROPOSED_MODEL,), PROPOSED_SEEDS)
    label = paper.MODEL_LABELS[PROPOSED_MODEL]
    head = (f"**Does the paper's protocol (batch 256, dropout 0.1) bring {label}'s seeds 0-2 together? "
            f"(experiments/{PROPOSED_EXPERIMENT}.toml, descriptive)")
    missing = protocol_not_read(head, cand, committed, need)
    if missing:
        return missing
    (cand, c), (committed, b) = by_seed(cand), by_seed(committed)
    need_tsr = b.mean() - PROTOCOL_MARGIN
    narrow, level = c.max() - c.min() <= metrics.SEEDS_WITHIN_PTS, c.mean() >= need_tsr - 1e-9
    return (f"{head}: the reading {'holds' if narrow and level else 'does not hold'}.** "
            f"{label} on pick-and-place, seeds {', '.join(map(str, PROPOSED_SEEDS))}, 50 development starts "
            f"each: {counts_text(seed_counts(cand))} (range {c.max() - c.min():.0f} points, at most "
            f"{metrics.SEEDS_WITHIN_PTS:.0f} needed: {'met' if narrow else 'not met'}), pooled TSR {c.mean():.1f}% "
            f"against the committed setting's {b.mean():.1f}% ({counts_text(seed_counts(committed))}; at least "
            f"{need_tsr:.1f}% needed: {'met' if level else 'not met'}); validation L_rec "
            f"{' / '.join(f'{v:.3f}' for v in cand['val_rec'])}. Three seeds within the criterion did not hold "
            "at fresh seeds before (tables/levers.md), so a 'holds' asks for seeds 3-5 first.")


def lstm_reading(per_job: pd.DataFrame, case: str) -> str:
    """One of LSTM_CASES for CVAE-LSTM against the person case at seeds 0-2, or which of the
    trainings are missing."""
    base, cand, need = lever_inputs(per_job, RULE_BASE, case, (LSTM_MODEL,), RULE_SEEDS)
    label, gain = paper.MODEL_LABELS[LSTM_MODEL], metrics.LEVER_GAIN // 2
    head = f"**Does {LSTM_CASES[case]} help {label}? (experiments/{EXPERIMENT}.toml case {case}, descriptive)"
    missing = protocol_not_read(head, cand, base, need, names=(case, "the person case"))
    if missing:
        return missing
    cand, c = by_seed(cand)
    got, had = int(cand["successes"].sum()), int(base["successes"].sum())
    narrow, level = c.max() - c.min() <= metrics.SEEDS_WITHIN_PTS, got >= had + gain
    return (f"{head}: the reading {'holds' if narrow and level else 'does not hold'}.** {label} on "
            f"pick-and-place, seeds {', '.join(map(str, RULE_SEEDS))}, 50 development starts each: "
            f"{counts_text(seed_counts(cand))} (range {c.max() - c.min():.0f} points, at most "
            f"{metrics.SEEDS_WITHIN_PTS:.0f} needed: {'met' if narrow else 'not met'}), {got} of "
            f"{int(cand['n'].sum())} successes against the person case's {had} "
            f"({counts_text(seed_counts(base))}; at least {had + gain} needed: "
            f"{'met' if level else 'not met'}).")


def render(pool: pd.DataFrame, con: pd.DataFrame, run_dir: Path, rule_lines: tuple = ()) -> str:
    interval = lambda lo, hi, fmt: "--" if np.isnan(lo) else f"[{lo:{fmt}}, {hi:{fmt}}]"  # noqa: E731
    rows = [[r.case, paper.MODEL_LABELS[r.model], r.per_seed + ("" if r.seeds == 3 else
                                                                 f" ({r.seeds} of 3 seeds)"),
             f"{r.tsr:.1f}%", interval(r.lo, r.hi, ".1f"), r.failures or "-"] for r in pool.itertuples()]
    top = tables.markdown("The demos study over training seeds (pick-and-place, development starts)",
                          ["case", "model", "successes per seed (0 / 1 / 2)", "TSR pooled",
                           "95% interval (t over seeds)", "failures per seed"], rows,
                          f"Generated by scripts/demos_seeds.py from {run_dir} (experiments/"
                          f"{EXPERIMENT}.toml): each job trains one model with one seed on one case's "
                          f"demos, weights {paper.EVALUATED_ARM} (paper.EVALUATED_ARM), rolled out on "
                          "the 50 development starts at neutral z.")
    crow = [[r.contrast, r.per_seed, f"{r.diff_pts:+.1f}", interval(r.lo, r.hi, "+.1f"), r.verdict]
            for r in con.itertuples()]
    bottom = tables.markdown("Contrasts, in TSR points, the seed as the unit",
                             ["contrast", "per seed", "mean", "95% interval (t over seeds)", "verdict"],
                             crow, "Difference of the two cases' TSRs at each training seed; the "
                             "interval a Student t over the per-seed differences; holds = it "
                             "excludes 0.")
    return top + "\n" + bottom + "".join(f"\n{line}\n" for line in rule_lines)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run-dir", type=Path, default=Path("results/cpu/pilots/demos_seeds"))
    ap.add_argument("--confirm-run-dir", type=Path, default=Path("results/cpu/pilots/dropout_confirm"))
    ap.add_argument("--noise-run-dir", type=Path, default=Path("results/cpu/pilots/noise_confirm"))
    ap.add_argument("--protocol-run-dir", type=Path, default=Path("results/cpu/pilots/paper_protocol"))
    ap.add_argument("--proposed-protocol-run-dir", type=Path,
                    default=Path("results/cpu/pilots/paper_protocol_proposed"))
    ap.add_argument("--tables", type=Path, default=Path("results/cpu/tables"))
    args = ap.parse_args(argv)
    per_job = job_successes(args.run_dir)
    if per_job.empty:
        raise StageError(f"no finished job of {EXPERIMENT} under {args.run_dir} "
                         f"(run scripts/sweep.py {EXPERIMENT})")
    pool, con = pooled(per_job), contrasts(per_job)
    write_csv(args.tables / "demos_seeds.csv", per_job.merge(
        pool[["case", "task", "model", "tsr", "lo", "hi"]], on=["case", "task", "model"]))
    write_csv(args.tables / "demos_seeds_contrasts.csv", con)
    confirm = job_successes(args.confirm_run_dir, CONFIRM_EXPERIMENT)
    if not confirm.empty:
        write_csv(args.tables / "demos_seeds_confirm.csv", confirm)
    noise = job_successes(args.noise_run_dir, NOISE_EXPERIMENT, val_rec=True)
    if not noise.empty:
        write_csv(args.tables / "noise_confirm.csv", noise)
    protocol = job_successes(args.protocol_run_dir, PROTOCOL_EXPERIMENT, val_rec=True)
    if not protocol.empty:
        write_csv(args.tables / "paper_protocol.csv", protocol)
    proposed = job_successes(args.proposed_protocol_run_dir, PROPOSED_EXPERIMENT, val_rec=True)
    if not proposed.empty:
        write_csv(args.tables / "paper_protocol_proposed.csv", proposed)
    text = render(pool, con, args.run_dir, tuple(lever_rule(per_job, c) for c in RULE_CANDIDATES)
                  + tuple(lstm_reading(per_job, c) for c in LSTM_CASES)
                  + (confirm_rule(confirm),) + confirm_outside(confirm)
                  + (noise_reading(noise, confirm) if not noise.empty else ())
                  + ((protocol_reading(protocol, six_committed(per_job, confirm)),)
                     if not protocol.empty else ())
                  + ((proposed_protocol_reading(proposed, per_job),) if not proposed.empty else ()))
    write_text(args.tables / "demos_seeds.md", text)
    print(text)


if __name__ == "__main__":
    run_stage(main)
