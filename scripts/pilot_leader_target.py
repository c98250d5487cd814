"""Pilot (not a stage): does predicting the *leader's* states as the command help the closed loop?

Our models (DESIGN.md) predict the follower's own recorded states, and 04_rollout commands them to
the follower's position/force controller. The authors' earlier work (Bi-ACT; Sasagawa et al.)
predicts the leader's states instead: what the 4-channel law gave the follower during the demo.
tables/oracle_state_gap.md shows that replaying the leader's states halves the finger-torque gap
a perfect replay hands the policy. This pilot trains one ACT baseline on pick-and-place exactly
as the `cpu` profile does (same windows, split, normalisation, sizes, batch, steps, β), except
that its target window is the demo's leader command [q_l, dq_l, -tau_l] conditioned on the
follower's s_t, and rolls it out on matched set 0 (with and without the object offset) through
the same loop. It writes results/cpu/pilots/leader_target.{csv,md}.

Usage: .venv/bin/python scripts/pilot_leader_target.py [--run-dir results/cpu] [--steps 3200]
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import torch

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from common import models, paper, rollout, tables, tasks  # noqa: E402
from common.bilateral import leader_as_command  # noqa: E402
from common.dataset import dataset_path, load_dataset  # noqa: E402
from common.io import StageError, run_stage, write_csv, write_text  # noqa: E402

TASK, MODEL = "pick_and_place", "act"
EVAL_SEED0 = 10_000  # 04_rollout.py's first evaluation seed: the same matched set 0


def _train_stage():
    spec = importlib.util.spec_from_file_location("train_stage", ROOT / "03_train.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def leader_rows(ds) -> np.ndarray:
    """The demos' leader commands [q_l, dq_l, -tau_l], row for row beside ds.states."""
    out = np.zeros_like(ds.states)
    for e, src in enumerate(ds.meta["sources"]):
        with np.load(ROOT / src if not Path(src).is_absolute() else src) as d:
            follower, leader = d["state"].astype(np.float32), d["leader_state"].astype(np.float32)
        rows = ds.row_episode == e
        if not np.array_equal(follower, ds.states[rows]):
            raise StageError(f"{src}: its follower rows differ from the dataset's")
        out[rows] = leader_as_command(leader)
    return out


def train(run_dir: Path, steps: int, seed: int = 0) -> tuple[models.CVAEPolicyNet, dict]:
    stage = _train_stage()
    cfg = stage.TrainConfig(run_dir=run_dir, profile="cpu", task=TASK, model=MODEL, seed=seed)
    ds = load_dataset(dataset_path(run_dir, TASK))
    target = ds.normalize(leader_rows(ds))
    cond = ds.normalize(ds.states)
    torch.manual_seed(seed)
    margs = stage.model_args(cfg, MODEL)
    net = models.build_model(MODEL, **margs).train()
    opt = torch.optim.Adam(net.parameters(), lr=paper.LEARNING_RATE, betas=paper.ADAM_BETAS)
    alpha, beta, _ = paper.LOSS_WEIGHTS[TASK][MODEL]
    train_starts = ds.starts[ds.is_train]
    offsets = np.arange(ds.window)
    rng = np.random.default_rng(seed + 1)
    batch = stage.profile_batch(cfg)
    t0 = time.perf_counter()
    for step in range(steps):
        rows = train_starts[rng.integers(0, len(train_starts), batch)][:, None] + offsets
        A = torch.from_numpy(target[rows])
        s_t = torch.from_numpy(cond[rows[:, 0]])
        mu, logvar = net.encode(A)
        z = mu + torch.randn_like(mu) * torch.exp(0.5 * logvar)
        rec = models.reconstruction_loss(net.decode(z, s_t), A, paper.REC_REDUCTION)
        loss = alpha * rec + beta * models.kl_divergence(mu, logvar)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), paper.GRAD_CLIP_NORM)
        opt.step()
        if step % 800 == 0 or step == steps - 1:
            print(f"leader-target ACT step {step}: rec {rec.item():.4f} ({time.perf_counter() - t0:.0f} s)")
    ckpt = {"model_name": MODEL, "task": TASK, "model_args": margs, "label_names": ds.label_names,
            "step": steps, "mean": torch.from_numpy(ds.mean), "std": torch.from_numpy(ds.std)}
    return net.eval(), ckpt


def main(args) -> None:
    run_dir = Path(args.run_dir)
    torch.set_num_threads(args.threads)
    net, ckpt = train(run_dir, args.steps)
    policy = models.Policy(ckpt, net, device="cpu")
    specs = rollout.grid_specs(MODEL, EVAL_SEED0, n_sets=1, zero_offset_set=True)
    results = rollout.run_batch(TASK, policy, specs)
    rows = []
    for r in results:
        first = tasks.first_grasp_attempt(r["episode"])
        rows.append({"name": r["spec"].name, "zero_offset": r["spec"].zero_offset,
                     "success": not r["failure_reason"], "failure_reason": r["failure_reason"],
                     "grasp_jaw_mm": round(first["jaw_mm"], 2), "grasp_across_mm": round(first["across_mm"], 2),
                     "grasp_along_hand_mm": round(first["along_hand_mm"], 2), "grasp_taken": first["taken"]})
    frame = pd.DataFrame(rows)
    out = run_dir / "pilots"
    write_csv(out / "leader_target.csv", frame)
    main_df = pd.read_csv(run_dir / "rollouts" / TASK / MODEL / "rollouts.csv")
    main_df = main_df[(main_df["kind"] == "grid") & (main_df["init_set"] == 0)]
    table = []
    for label, df in (("follower states (the cpu run's ACT)", main_df),
                      (f"leader states (this pilot, {args.steps} steps)", frame)):
        for zero in (False, True):
            part = df[df["zero_offset"].astype(bool) == zero]
            k = int(part["success"].astype(bool).sum())
            table.append([label, "zero" if zero else "set 0's", tables.tsr_text(k, len(part)),
                          f"{int(part['grasp_taken'].astype(bool).sum())}/{len(part)}",
                          f"{part['grasp_jaw_mm'].abs().median():.1f}",
                          f"{part['grasp_across_mm'].abs().median():.1f}",
                          f"{part['grasp_along_hand_mm'].median():.1f}"])
    md = tables.markdown(
        "Pilot: ACT on pick-and-place trained to predict the leader's states as the command",
        ["target", "object offset", "TSR", "first closing took the block", "jaw (mm, median of abs)",
         "across", "along hand"], table,
        "Generated by scripts/pilot_leader_target.py: the same windows, split, normalisation, "
        "sizes, batch, steps and beta as the cpu profile's ACT; one seed; matched set 0 of "
        "04_rollout.py (13 z_cmd settings) with its object offset and at zero offset.")
    write_text(out / "leader_target.md", md)
    print(md)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run-dir", default="results/cpu")
    ap.add_argument("--steps", type=int, default=3200)
    ap.add_argument("--threads", type=int, default=2)
    run_stage(lambda: main(ap.parse_args()))
