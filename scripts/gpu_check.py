"""The prepared GPU check: train each wiping model briefly at the paper's sizes on the device, time
it, project the `paper` profile's wall time, and roll one model out on the CPU.

For each of the four wiping models and each training variant (plain; fused Adam; fused Adam +
torch.compile(mode="reduce-overhead"), i.e. CUDA graphs), 03_train.py's own training loop runs
twice, for --warmup and for --warmup + --steps steps, so the rate excludes start-up, cuDNN
autotuning and compilation: samples/s = steps * batch / (t_long - t_short). The projection is
paper.EPOCHS x (training windows // 256) steps at the best variant's rate. Checkpoints are saved
on the device and loaded on the CPU (map_location) for a short rollout when MuJoCo is installed
(the GPU machines here have no MuJoCo: the JSON then says so, and `--rollout-only` repeats that
step on a machine that has it).

Inputs:  --dataset (default results/cpu/datasets/wiping.npz, from 02_label.py)
Outputs: --run-dir (default results/gpu_check)/checkpoints/wiping/<model>/model.pt, and the JSON
         --out (default <run-dir>/gpu_check.json): device name, torch version, per model and
         variant the seconds per step and samples/s, the projected paper-profile hours, the rollout
Usage:   python scripts/gpu_check.py [--steps 200] [--warmup 30] [--device auto]
         bash scripts/gpu_check.sh           # the same, as one command of at most ~8 min on a GPU
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import sys
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from common import paper  # noqa: E402
from common.io import load_script  # noqa: E402
from common.learn import models  # noqa: E402
from common.learn.dataset import dataset_path, load_dataset  # noqa: E402

VARIANTS = {"plain": dict(fused_adam=False, compile="none"),
            "fused": dict(fused_adam=True, compile="none"),
            "fused+graphs": dict(fused_adam=True, compile="reduce-overhead")}


def train_stage():
    return load_script(ROOT / "03_train.py", "train_stage")


def timed_training(stage, ds, cfg, name: str, device: torch.device) -> float:
    if device.type == "cuda":
        torch.cuda.synchronize()
    t0 = time.perf_counter()
    stage.train_one(cfg, ds, name, device)
    if device.type == "cuda":
        torch.cuda.synchronize()
    return time.perf_counter() - t0


def rollout_check(run_dir: Path) -> dict:
    try:
        import mujoco  # noqa: F401
    except ImportError:
        return {"status": "skipped: MuJoCo is not installed here (run --rollout-only elsewhere)"}
    from common.evaluate import rollout
    from common.learn.models import load_policy
    ckpt = run_dir / "checkpoints" / "wiping" / "act_proposed" / "model.pt"
    policy = load_policy(ckpt, device="cpu")  # trained on the device, loaded on the CPU
    spec = rollout.grid_specs("act_proposed", 10_000, 1)[0]
    t0 = time.perf_counter()
    (r,) = rollout.run_batch("wiping", policy, [spec], horizon_s=4.0)
    return {"status": "ok", "checkpoint": str(ckpt), "simulated_s": r["duration_s"],
            "wall_s": time.perf_counter() - t0, "failure_reason_at_4s": r["failure_reason"]}


def main(a) -> None:
    run_dir = Path(a.run_dir)
    out = Path(a.out) if a.out else run_dir / "gpu_check.json"
    if a.rollout_only:
        report = json.loads(out.read_text()) if out.exists() else {}
        report["rollout_cpu"] = rollout_check(run_dir)
        out.write_text(json.dumps(report, indent=2))
        print(json.dumps(report["rollout_cpu"], indent=2))
        return
    device = torch.device("cuda" if a.device == "auto" and torch.cuda.is_available()
                          else ("cpu" if a.device == "auto" else a.device))
    dst = dataset_path(run_dir, "wiping")
    dst.parent.mkdir(parents=True, exist_ok=True)
    if not dst.exists():
        os.link(a.dataset, dst) if Path(a.dataset).stat().st_dev == dst.parent.stat().st_dev \
            else dst.write_bytes(Path(a.dataset).read_bytes())
    ds = load_dataset(dst)
    n_train = int(ds.split(True).size)
    stage = train_stage()
    report = {"device": torch.cuda.get_device_name(device) if device.type == "cuda" else platform.processor() or "cpu",
              "torch": torch.__version__, "batch": paper.BATCH_SIZE, "train_windows": n_train,
              "steps_timed": a.steps, "warmup_steps": a.warmup, "models": {}}
    names = a.variants.split(",") if (device.type == "cuda" or a.all_variants) else ["plain"]
    variants = {v: VARIANTS[v] for v in names}
    for name in paper.MODELS:
        arch = models.MODEL_ARCH[name]
        per = {}
        for vname, flags in variants.items():
            base = stage.TrainConfig(run_dir=str(run_dir), profile="paper", task="wiping", model=name,
                                     device=device.type, threads=a.threads, force=True,
                                     val_windows=256, log_every=10_000, val_every=10_000,
                                     save_every=10_000, **flags)
            t_short = timed_training(stage, ds, dataclasses.replace(base, steps=a.warmup), name, device)
            t_long = timed_training(stage, ds, dataclasses.replace(base, steps=a.warmup + a.steps),
                                    name, device)
            sec = max(t_long - t_short, 1e-9) / a.steps
            per[vname] = {"s_per_step": sec, "samples_per_s": paper.BATCH_SIZE / sec}
            print(f"{name} [{vname}]: {sec * 1000:.1f} ms/step, {paper.BATCH_SIZE / sec:.0f} samples/s",
                  flush=True)
        best = min(per, key=lambda k: per[k]["s_per_step"])
        steps = paper.EPOCHS[arch] * max(1, n_train // paper.BATCH_SIZE)
        report["models"][name] = {"variants": per, "best": best, "paper_steps": steps,
                                  "paper_hours": steps * per[best]["s_per_step"] / 3600}
    report["paper_profile_hours_one_after_another"] = sum(m["paper_hours"] for m in report["models"].values())
    report["rollout_cpu"] = rollout_check(run_dir)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=2))
    print(json.dumps({k: v for k, v in report.items() if k != "models"}, indent=2))


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run-dir", default="results/gpu_check")
    ap.add_argument("--dataset", default="results/cpu/datasets/wiping.npz")
    ap.add_argument("--out", default="")
    ap.add_argument("--steps", type=int, default=200, help="timed steps per model and variant")
    ap.add_argument("--warmup", type=int, default=30, help="steps of the short run subtracted")
    ap.add_argument("--device", default="auto")
    ap.add_argument("--threads", type=int, default=4)
    ap.add_argument("--variants", default="plain,fused,fused+graphs",
                    help=f"comma-separated, of {', '.join(VARIANTS)} (on the CPU only plain, unless "
                         f"--all-variants)")
    ap.add_argument("--all-variants", action="store_true", help="also time --variants on the CPU")
    ap.add_argument("--rollout-only", action="store_true",
                    help="only the CPU rollout of the saved ACT (Proposed) checkpoint")
    main(ap.parse_args())
