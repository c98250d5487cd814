"""Ablation of the readings of the paper's losses that decide whether the constrained latents work.

Trains both proposed wiping models (one seed, the same data and budget) for every combination of
  label_input    what the weak-label MLPs read in training: the sample z^c_s (the paper's text) or mu
  rec_reduction  eq. (L_rec) over the 24 state dims: sum (squared norm) or mean
plus two protocol rows at the same wall time with the paper's batch 256 (and, for the LSTM, its
hidden 256) instead of the `cpu` profile's trade (03_train.py CPU_*), and writes, per variant:
KL and sigma per latent dim, val L_rec / L_modi, the Spearman matrix of every latent dim against
every directive (so entanglement shows), and the weak-label heads dead at initialisation.

Inputs:  DIR/datasets/wiping.npz (02_label.py)
Outputs: DIR/ablation/<variant>/checkpoints/wiping/<model>/...   (03_train.py's usual artefacts)
         DIR/tables/ablation_latent.{md,csv}
Usage:   .venv/bin/python scripts/ablation_latent.py --run-dir results/cpu [--fraction 0.5] [--jobs 2]
         .venv/bin/python scripts/ablation_latent.py --run-dir results/cpu --summarise-only
Training runs as 03_train.py subprocesses (1 thread each, `--jobs` at a time) and resumes.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import torch

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from common import models, paper, tables  # noqa: E402
from common.io import StageError, run_stage, write_csv, write_text  # noqa: E402

TASK = "wiping"
MODELS = ("cvae_lstm_proposed", "act_proposed")
# Step budgets at the cpu profile's batch and width (03_train.py CPU_BATCH, CPU_LSTM_HIDDEN), times
# --fraction, and the seconds per step measured for 1 thread with the other core busy (0.173 s
# LSTM hidden 128 batch 64, 3.0 s hidden 256 batch 256; ACT 0.122 s at batch 64, 0.489 s at 256):
# the protocol rows get the steps that take the same wall time. (The committed ablation ran
# 1600 LSTM and 2000 ACT steps; the cpu profile then settled on 3200 steps for both.)
CPU_STEPS = {"cvae_lstm_proposed": 3200, "act_proposed": 4000}
SEC_PER_STEP = {("cvae_lstm_proposed", "cpu"): 0.173, ("cvae_lstm_proposed", "paper"): 3.0,
                ("cvae_lstm_proposed", "batch32"): 0.074, ("cvae_lstm_proposed", "hidden64"): 0.051,
                ("act_proposed", "cpu"): 0.122, ("act_proposed", "paper"): 0.489,
                ("act_proposed", "batch32"): 0.067}
# Protocol rows besides the paper's sizes: (variant, protocol text, extra flags) per model.
PROTOCOLS = {
    "cvae_lstm_proposed": [("batch32", "batch 32", ["--batch-size", "32"]),
                           ("hidden64", "LSTM hidden 64", ["--lstm-hidden", "64"])],
    "act_proposed": [("batch32", "batch 32", ["--batch-size", "32"])],
}


def variants(fraction: float) -> list[dict]:
    """(name, model, extra 03_train flags, description) of every training of the ablation."""
    out = []
    for model in MODELS:
        steps = max(1, int(round(CPU_STEPS[model] * fraction)))
        for label_input in paper.LABEL_INPUTS:
            for red in paper.REC_REDUCTIONS:
                out.append(dict(variant=f"{label_input}_{red}", model=model, steps=steps,
                                label_input=label_input, rec_reduction=red, protocol="cpu",
                                flags=["--label-input", label_input, "--rec-reduction", red]))
        # The paper's batch (and LSTM width) in the same wall time, with the paper's readings.
        eq = max(1, int(round(steps * SEC_PER_STEP[(model, "cpu")] / SEC_PER_STEP[(model, "paper")])))
        flags = ["--label-input", "sample", "--rec-reduction", "<main>", "--batch-size", "256"]
        if model.startswith("cvae_lstm"):
            flags += ["--lstm-hidden", str(paper.LSTM_HIDDEN_DIM)]
        out.append(dict(variant="paper_batch", model=model, steps=eq, label_input="sample",
                        rec_reduction="<main>", protocol="paper sizes, batch 256", flags=flags))
        for name, text, extra in PROTOCOLS[model]:  # other trades at the same wall time
            eq = max(1, int(round(steps * SEC_PER_STEP[(model, "cpu")] / SEC_PER_STEP[(model, name)])))
            out.append(dict(variant=name, model=model, steps=eq, label_input="sample",
                            rec_reduction="<main>", protocol=text,
                            flags=["--label-input", "sample", "--rec-reduction", "<main>"] + extra))
    return out


def run_dir_of(root: Path, v: dict) -> Path:
    return root / "ablation" / v["variant"]


def link_dataset(root: Path, vdir: Path) -> None:
    src = root / "datasets" / f"{TASK}.npz"
    if not src.exists():
        raise StageError(f"missing dataset {src} (run 02_label.py first)")
    dst = vdir / "datasets" / f"{TASK}.npz"
    dst.parent.mkdir(parents=True, exist_ok=True)
    if not dst.exists():
        os.link(src, dst)


def train_all(root: Path, vs: list[dict], jobs: int, main_reduction: str) -> None:
    queue = []
    for v in vs:
        vdir = run_dir_of(root, v)
        link_dataset(root, vdir)
        flags = [main_reduction if f == "<main>" else f for f in v["flags"]]
        cmd = [sys.executable, str(ROOT / "03_train.py"), "--profile", "cpu", "--run-dir", str(vdir),
               "--task", TASK, "--model", v["model"], "--steps", str(v["steps"]), "--threads", "1",
               "--jobs", "1", "--resume"] + flags
        queue.append((v, cmd, vdir / f"train_{v['model']}.log"))
    running = []
    while queue or running:
        while queue and len(running) < jobs:
            v, cmd, log = queue.pop(0)
            print(f"+ {v['variant']}/{v['model']}: {' '.join(cmd[1:])} > {log}", flush=True)
            running.append((v, subprocess.Popen(cmd, stdout=open(log, "w"), stderr=subprocess.STDOUT,
                                                env=dict(os.environ, PYTHONPATH=str(ROOT))),
                            time.perf_counter()))
        time.sleep(2)
        for item in list(running):
            v, p, t0 = item
            if p.poll() is not None:
                running.remove(item)
                if p.returncode:
                    raise StageError(f"training {v['variant']}/{v['model']} failed "
                                     f"(see {run_dir_of(root, v) / ('train_' + v['model'] + '.log')})")
                print(f"= {v['variant']}/{v['model']}: done in {time.perf_counter() - t0:.0f} s",
                      flush=True)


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


def summarise(root: Path, vs: list[dict], main_reduction: str) -> pd.DataFrame:
    rows = []
    for v in vs:
        out = run_dir_of(root, v) / "checkpoints" / TASK / v["model"]
        lat_path, log_path = out / "latents.json", out / "log.jsonl"
        if not lat_path.exists():
            print(f"warning: {lat_path} missing, row skipped", file=sys.stderr)
            continue
        lat = json.loads(lat_path.read_text())
        log = [json.loads(line) for line in log_path.read_text().splitlines()]
        val = [r for r in log if r["split"] == "val"][-1]
        ckpt = torch.load(out / "model.pt", map_location="cpu", weights_only=True)
        row = dict(model=v["model"], variant=v["variant"], label_input=v["label_input"],
                   rec_reduction=main_reduction if v["rec_reduction"] == "<main>" else v["rec_reduction"],
                   protocol=v["protocol"], batch=int(ckpt["batch_size"]),
                   hidden=int(ckpt["model_args"].get("hidden", ckpt["model_args"].get("d_model"))),
                   steps=int(ckpt["step"]), val_rec_mse=float(val["rec"]), val_modi=float(val["modi"]),
                   dead_heads_at_init=int(sum(ckpt["dead_heads_at_init"])))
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


def markdown(frame: pd.DataFrame, dead: dict, fraction: float) -> str:
    def f(v, digits=2):
        return "nan" if not np.isfinite(v) else f"{v:.{digits}f}"
    lines = [f"# Ablation: what the weak-label heads read, and how L_rec reduces the state dims\n",
             f"Wiping, seed 0, the same data, the same budget per model (steps column; the protocol "
             f"rows: the same wall time at the paper's batch 256). rho = Spearman of the "
             f"latent mean on validation windows against each directive's weak label "
             f"(phys = physical, temp = temporal); z1 should carry physical, z2 temporal, z3 "
             f"neither. val L_rec is the mean squared error per state dim in every row.\n"]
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
    root = Path(args.run_dir)
    vs = variants(args.fraction)
    if not args.summarise_only:
        todo = [v for v in vs if not args.only or v["variant"] in args.only.split(",")]
        train_all(root, todo, args.jobs, args.main_reduction)
    frame = summarise(root, vs, args.main_reduction)
    if frame.empty:
        raise StageError(f"no finished ablation trainings under {root / 'ablation'}")
    dead = dead_head_fraction()
    write_csv(root / "tables" / "ablation_latent.csv", frame)
    write_text(root / "tables" / "ablation_latent.md", markdown(frame, dead, args.fraction))
    print(markdown(frame, dead, args.fraction))


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run-dir", default="results/cpu")
    ap.add_argument("--fraction", type=float, default=0.5,
                    help="step budget as a fraction of the cpu profile's (default 0.5)")
    ap.add_argument("--jobs", type=int, default=2, help="trainings at once (1 thread each)")
    ap.add_argument("--main-reduction", default=paper.REC_REDUCTION, choices=paper.REC_REDUCTIONS,
                    help="L_rec reduction of the protocol rows")
    ap.add_argument("--summarise-only", action="store_true", help="only write the tables")
    ap.add_argument("--only", default="", help="train only these variants (comma-separated)")
    run_stage(lambda: main(ap.parse_args()))
