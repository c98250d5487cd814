"""Ablation of the readings of the paper's losses that decide whether the constrained latents work:
the summary of the declared experiment experiments/ablation_latent.toml.

The experiment (run by scripts/sweep.py through submitit; reproduce_all.sh --ablation runs both)
trains both proposed wiping models (one seed, the same data and budget) for every combination of
  label_input    what the weak-label MLPs read in training: the sample z^c_s (the paper's text) or mu
  rec_reduction  eq. (L_rec) over the 24 state dims: sum (squared norm) or mean
plus protocol rows at the same wall time with the paper's batch 256 (and, for the LSTM, its
hidden 256) and other trades instead of the `cpu` profile's (03_train.py CPU_*). This script
writes, per training: KL and sigma per latent dim, val L_rec / L_modi, the Spearman matrix of every
latent dim against every directive (so entanglement shows), and the weak-label heads dead at
initialisation.

Inputs:  DIR/ablation/<variant>/checkpoints/wiping/<model>/...   (03_train.py's usual artefacts)
Outputs: DIR/tables/ablation_latent.{md,csv}
Usage:   .venv/bin/python scripts/sweep.py ablation_latent --set run_dir=results/cpu
         .venv/bin/python scripts/ablation_latent.py --run-dir results/cpu
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import torch

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from common import paper, sweep  # noqa: E402
from common.learn import models  # noqa: E402
from common.evaluate import tables  # noqa: E402
from common.io import StageError, last_validation, run_stage, write_csv, write_text  # noqa: E402

TASK = "wiping"
EXPERIMENT = "ablation_latent"  # experiments/ablation_latent.toml: the 13 trainings, as data
CPU_BATCH, CPU_LSTM_HIDDEN = 64, 128  # = 03_train.py's cpu profile (the rows without those flags)


def variants(run_dir: str, main_reduction: str) -> list[dict]:
    """Every training of the ablation (the experiment's cases), with its run dir."""
    _, jobs = sweep.load_experiment(EXPERIMENT, {"run_dir": run_dir, "main_reduction": main_reduction})
    return [dict(j.params, rec_reduction=j.params["rec_reduction"].format(main_reduction=main_reduction),
                 dir=j.job_dir) for j in jobs]


def dead_head_fraction(n_inits: int = 2000) -> dict:
    """Fraction of default-initialised 1->3->3->1 ReLU heads whose input gradient is 0 everywhere
    on the inputs they would read at the start: mu ~ 0 (input 0) or a sample ~ N(0, 1)."""
    x_mu = torch.zeros(256, 1, requires_grad=True)
    x_sample = torch.randn(256, 1, generator=torch.Generator().manual_seed(0)).requires_grad_(True)
    dead = {"mu": 0, "sample": 0}
    for seed in range(n_inits):
        torch.manual_seed(seed)
        head = models.LabelPredictor()
        for key, x in (("mu", x_mu), ("sample", x_sample)):
            (g,) = torch.autograd.grad(head(x).sum(), x)
            dead[key] += bool((g == 0).all())
    return {k: v / n_inits for k, v in dead.items()}


def summarise(vs: list[dict]) -> pd.DataFrame:
    rows = []
    for v in vs:
        out = Path(v["dir"]) / "checkpoints" / TASK / v["model"]
        lat_path, log_path = out / "latents.json", out / "log.jsonl"
        if not lat_path.exists():
            print(f"warning: {lat_path} missing, row skipped", file=sys.stderr)
            continue
        lat = json.loads(lat_path.read_text())
        val = last_validation(log_path)
        # from the committed files only (no checkpoint needed): sizes from the case's flags
        flags = v["flags"]

        def flag(name, default):
            return int(flags[flags.index(name) + 1]) if name in flags else default
        width = (flag("--lstm-hidden", CPU_LSTM_HIDDEN) if v["model"].startswith("cvae_lstm")
                 else paper.ACT_HIDDEN_DIM)
        row = dict(model=v["model"], variant=v["variant"], label_input=v["label_input"],
                   rec_reduction=v["rec_reduction"], protocol=v["protocol"],
                   batch=flag("--batch-size", CPU_BATCH), hidden=width, steps=int(val["step"]),
                   val_rec_mse=float(val["rec"]), val_modi=float(val["modi"]),
                   dead_heads_at_init=sum(bool(lat[f"z{k}"]["dead_at_init"]) for k in (1, 2)))
        # val rec is reported per state dim whatever the training reduction (comparable rows)
        if row["rec_reduction"] == "sum":
            row["val_rec_mse"] /= paper.STATE_DIM
        for k in (1, 2, 3):
            d = lat["per_dim"][f"z{k}"]
            row[f"kl_z{k}"], row[f"sigma_z{k}"] = d["kl"], d["sigma"]
            for name in paper.DIRECTIVES[TASK]:
                row[f"rho_z{k}_{name}"] = d["spearman"][name]
        rows.append(row)
    return pd.DataFrame(rows)


def markdown(frame: pd.DataFrame, dead: dict) -> str:
    def f(v, digits=2):
        return "nan" if not np.isfinite(v) else f"{v:.{digits}f}"
    lines = ["# Ablation: what the weak-label heads read, and how L_rec reduces the state dims\n",
             "Wiping, seed 0, the same data, the same budget per model (steps column; the protocol "
             "rows: the same wall time at the paper's batch 256). rho = Spearman of the "
             "latent mean on validation windows against each directive's weak label "
             "(phys = physical, temp = temporal); z1 should carry physical, z2 temporal, z3 "
             "neither. val L_rec is the mean squared error per state dim in every row.\n"]
    head = ["model", "heads read", "L_rec over dims", "protocol", "steps", "val L_rec", "val L_modi",
            "KL z1/z2/z3", "sigma z1/z2/z3", "rho z1 phys/temp", "rho z2 phys/temp",
            "rho z3 phys/temp", "dead heads at init"]
    rows = [[paper.MODEL_LABELS[r.model], r.label_input, r.rec_reduction,
             f"{r.protocol} (batch {r.batch}, width {r.hidden})", str(r.steps), f(r.val_rec_mse, 3),
             f(r.val_modi), "/".join(f(r[f"kl_z{k}"]) for k in (1, 2, 3)),
             "/".join(f(r[f"sigma_z{k}"]) for k in (1, 2, 3))]
            + [f"{f(r[f'rho_z{k}_physical'])}/{f(r[f'rho_z{k}_temporal'])}" for k in (1, 2, 3)]
            + [f"{r.dead_heads_at_init}/2"] for _, r in frame.iterrows()]
    lines += tables.markdown_rows(head, rows)
    lines.append(f"\nOver 2000 default initialisations of a 1->3->3->1 ReLU head, the input "
                 f"gradient is zero everywhere for {100 * dead['mu']:.1f}% when it reads mu = 0 "
                 f"(the posterior mean at the start) and for {100 * dead['sample']:.1f}% when it "
                 f"reads samples ~ N(0, 1).\n")
    return "\n".join(lines)


def main(args) -> None:
    vs = variants(args.run_dir, args.main_reduction)
    frame = summarise(vs)
    if frame.empty:
        raise StageError(f"no finished ablation trainings under {args.run_dir}/ablation (run "
                         f"scripts/sweep.py {EXPERIMENT} --set run_dir={args.run_dir} first)")
    dead = dead_head_fraction()
    root = Path(args.run_dir)
    write_csv(root / "tables" / "ablation_latent.csv", frame)
    write_text(root / "tables" / "ablation_latent.md", markdown(frame, dead))
    print(markdown(frame, dead))


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run-dir", default="results/cpu")
    ap.add_argument("--main-reduction", default=paper.REC_REDUCTION, choices=paper.REC_REDUCTIONS,
                    help="L_rec reduction of the protocol rows (as the experiment's main_reduction)")
    run_stage(lambda: main(ap.parse_args()))
