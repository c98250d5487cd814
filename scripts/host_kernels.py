"""Which of this host's CPU-dispatched numpy and OpenBLAS kernels reach the simulation: each
numpy call the 2 ms loop makes, and the demonstrations themselves, under the host's own kernels
and under each library's baseline kernels.

numpy picks vector kernels for some functions at run time by the CPU (X86_V3 = AVX2, X86_V4 =
AVX-512 on x86), and OpenBLAS, which computes its matrix products, picks a core type. A function
whose result depends on that choice makes the simulation's last bits depend on the CPU; the
bilateral loop amplifies them. This script measures, on the host it runs on:

- function rows: each numpy call of the simulation's step (the controller's friction model and
  matrix-vector product, the operator's strokes and noise filter, the grasp frame), evaluated in a
  child process on fixed inputs under each setting; `same` is whether its output has the same bits
  as under the host's default kernels;
- collection rows: `01_collect.py` (cpu profile, seed 0) of each task under each setting,
  compared file by file with the default run: episodes whose arrays differ, the largest
  difference of the recorded state, and the reference trials whose features differ; and the
  default run's reference features and the demos' tracking statistics against the committed
  collection's (the host that trained the committed weights; the episodes are not committed);
- rollout rows: `04_rollout.py` of the committed ACT weights (seed 0) on the first ROLLOUT_STARTS
  independent starts of each task, under each setting against the default run, and the default
  run against the committed `rollouts.csv` rows of the same starts: rollouts whose record differs
  in any number, the largest difference, and outcomes (success, failure reason) that differ.

Settings: default (the host's kernels), numpy_baseline (NPY_DISABLE_CPU_FEATURES = every dispatch
target the host supports, so numpy runs its baseline kernels), openblas_baseline
(OPENBLAS_CORETYPE=Prescott, OpenBLAS's SSE3 kernels) and glibc_baseline (GLIBC_TUNABLES masks
AVX2, FMA and FMA4, so that the C library's libm, which numpy's float64 sin, cos, exp and arctan2
call where numpy has no vector kernel of its own, and which MuJoCo calls, runs its SSE2 kernels
instead of its FMA ones). A setting that changes nothing on this host can still differ on another
CPU (AVX-512 kernels cannot run here); what the rows show is which functions have kernels that
round differently.

Outputs: TABLES/host_kernels.{csv,md}
With --check it only collects and rolls out under the host's kernels and compares both with the
committed files, for a user asking whether their CPU computes the committed bits (in about a
minute, against `--from-checkpoints`' 70); it writes nothing.

Usage:   .venv/bin/python scripts/host_kernels.py [--tables results/cpu/tables] [--jobs 2]
         .venv/bin/python scripts/host_kernels.py --check
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from common.evaluate import tables  # noqa: E402
from common.io import StageError, machine, numpy_dispatch, run_stage, write_csv, write_text  # noqa: E402

TASKS = ("wiping", "pick_and_place")
COLUMNS = ["kind", "task", "what", "setting", "same", "n", "n_differ", "max_abs_diff", "failed", "outcomes_differ",
           "where", "host"]
COMMITTED = ROOT / "results" / "cpu" / "data"  # the committed collection (its features and tracking)
CHECKPOINTS = ROOT / "results" / "cpu"  # the committed weights and their rollouts (run dir of 04_rollout)
ROLLOUT_MODEL = "act"  # the model whose rollouts are compared (its decoder is the larger network)
ROLLOUT_STARTS = 10  # the first independent starts of the committed 50 (each its own seed)
PRESCOTT = "Prescott"  # OpenBLAS's SSE3 core type: its baseline kernels on any x86-64
# glibc's libm picks FMA (or FMA4) variants of exp, sin, cos, tanh, atan2 ... at load time where the
# CPU has them (glibc >= 2.33 spells the masks so); masked, it runs its SSE2 code.
GLIBC_MASK = "glibc.cpu.hwcaps=-AVX2,-FMA,-FMA4"


def settings() -> dict[str, dict[str, str]]:
    """The environment each setting adds to a child process."""
    found = numpy_dispatch()
    out = {"default": {}}
    if found:  # a host with no dispatch target already runs numpy's baseline kernels
        out["numpy_baseline"] = {"NPY_DISABLE_CPU_FEATURES": " ".join(found)}
    x86 = platform.machine().lower() in ("x86_64", "amd64")
    if x86:  # Prescott is an x86 core type
        out["openblas_baseline"] = {"OPENBLAS_CORETYPE": PRESCOTT}
    libc, version = platform.libc_ver()
    if x86 and libc == "glibc" and tuple(int(v) for v in version.split(".")[:2]) >= (2, 33):
        out["glibc_baseline"] = {"GLIBC_TUNABLES": GLIBC_MASK}
    return out


# Each probed call: what it computes and where the simulation makes it.
FUNCTIONS = {
    "tanh": "tanh of an array: bilateral.Controller.model_torque, the friction model",
    "tanh_one": "tanh of one value",
    "matmul_pair": "64x96 matrix times vector: bilateral.Controller.step, the bilateral pair",
    "matmul_follower": "32x72 matrix times vector: bilateral.Controller.step, the follower alone",
    "matmul_frame": "3x3 matrix times vector: robot / simulator, the grasp frame",
    "matmul_jacobians": "3x7 and 7x3 matrices times vectors: scripted_operator, the Jacobians",
    "sin_one": "sin of one value: scripted_operator, the strokes",
    "cos_one": "cos of one value: scripted_operator, the strokes",
    "exp_one": "exp of one value: scripted_operator, the noise filter",
    "exp": "exp of an array: scripted_operator, the timing draws",
    "arctan2_one": "arctan2 of one pair: scripted_operator, the base pan's posture",
    "features": "sqrt, mean and abs: the features",
}
# What a collection row compares.
COMPARED = {
    "episodes": "every array of every episode file (demos and reference trials)",
    "reference_features": "the reference trials' features (reference/features.csv)",
    "tracking": "the demos' tracking statistics (tracking.json)",
    "starts": f"04_rollout.py: {ROLLOUT_MODEL}'s committed weights on the first {ROLLOUT_STARTS} "
              "independent starts (rollouts.csv)",
}


def probe_outputs() -> dict[str, np.ndarray]:
    """Each numpy call of the simulation's step on fixed inputs (the shapes the loop uses)."""
    rng = np.random.default_rng(0)
    x = rng.normal(0.0, 3.0, size=20000)
    one, other = x[:10000], x[10000:]  # 10000 scalar calls: a kernel that rounds otherwise only at times
    m_pair, m_one = rng.normal(size=(64, 96)), rng.normal(size=(32, 72))  # bilateral / rollout controller
    rot, jac = rng.normal(size=(3, 3)), rng.normal(size=(3, 7))
    return {
        "tanh": np.tanh(x),
        "tanh_one": np.array([np.tanh(v) for v in one]),
        "matmul_pair":
            np.concatenate([m_pair @ x[i:i + 96] for i in range(0, 9600, 96)]),
        "matmul_follower":
            np.concatenate([m_one @ x[i:i + 72] for i in range(0, 7200, 72)]),
        "matmul_frame":
            np.concatenate([rot.T @ x[i:i + 3] for i in range(0, 1500, 3)]),
        "matmul_jacobians":
            np.concatenate([np.concatenate([jac @ x[i:i + 7], jac.T @ x[i:i + 3]]) for i in range(0, 3500, 7)]),
        "sin_one": np.array([np.sin(v) for v in one]),
        "cos_one": np.array([np.cos(v) for v in one]),
        "exp_one": np.array([np.exp(v / 3) for v in one]),
        "exp": np.exp(x / 3),
        "arctan2_one": np.array([np.arctan2(u, v) for u, v in zip(one, other)]),
        "features": np.array([np.sqrt(np.mean(np.abs(x[:k]))) for k in range(1, 500)]),
    }


def probe() -> dict[str, str]:
    return {k: hashlib.sha256(np.ascontiguousarray(v, dtype=float).tobytes()).hexdigest()
            for k, v in probe_outputs().items()}


def child_env(extra: dict[str, str]) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items()
           if k not in ("NPY_DISABLE_CPU_FEATURES", "OPENBLAS_CORETYPE", "GLIBC_TUNABLES")}
    env.update(OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MUJOCO_GL=env.get("MUJOCO_GL", "egl"),
               PYTHONPATH=str(ROOT))
    env.update(extra)
    return env


def run_child(args: list[str], extra: dict[str, str], what: str) -> str:
    """A Python child process under one setting's environment; its stdout, or a one-line error."""
    out = subprocess.run([sys.executable, *args], env=child_env(extra), capture_output=True, text=True,
                         cwd=ROOT)
    if out.returncode:
        raise StageError(f"{what} failed under {extra or 'the default kernels'}: {out.stderr.strip()[-400:]}")
    return out.stdout


def run_probe(extra: dict[str, str]) -> dict[str, str]:
    return json.loads(run_child([__file__, "--probe"], extra, "the probe"))


def collect(extra: dict[str, str], run_dir: Path, task: str) -> Path:
    run_child([str(ROOT / "01_collect.py"), "--task", task, "--run-dir", str(run_dir), "--profile", "cpu",
               "--seed", "0"], extra, f"01_collect.py --task {task}")
    print(f"host_kernels: collected {task} under {run_dir.name}", flush=True)
    return run_dir / "data" / task


def moved(a, b) -> np.ndarray:
    """Where two arrays of numbers differ at all (NaN against NaN is no difference)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    return (a != b) & ~(np.isnan(a) & np.isnan(b))


def roll_out(extra: dict[str, str], out: Path, task: str) -> Path:
    """The committed ACT weights rolled out on the first ROLLOUT_STARTS starts into `out`."""
    run_child([str(ROOT / "04_rollout.py"), "--run-dir", str(CHECKPOINTS), "--rollouts-dir", str(out),
               "--task", task, "--model", ROLLOUT_MODEL, "--starts", str(ROLLOUT_STARTS), "--sets", "0",
               "--no-chunking", "--no-videos"], extra, f"04_rollout.py --task {task}")
    print(f"host_kernels: rolled out {task} under {out.parent.name}", flush=True)
    return out / task / ROLLOUT_MODEL / "rollouts.csv"


def compare_rollouts(a: Path, b: Path) -> dict:
    """Two rollouts.csv files' independent starts, matched by trial (the first's starts that the
    second has): how many differ in any number or text, the largest |difference| of a number, and
    how many outcomes (success, failure reason) differ."""
    fa, fb = (pd.read_csv(p) for p in (a, b))
    fa, fb = (f[f["kind"] == "starts"].set_index("trial").sort_index() for f in (fa, fb))
    fa = fa.loc[fa.index.isin(fb.index)]
    if fa.empty or list(fa.columns) != list(fb.columns):
        raise StageError(f"{a} and {b} do not hold the same starts")
    fb = fb.loc[fa.index]
    num = [c for c in fa.columns if pd.api.types.is_numeric_dtype(fa[c]) and pd.api.types.is_numeric_dtype(fb[c])]
    text = [c for c in fa.columns if c not in num and c != "trace"]
    xa, xb = fa[num].to_numpy(float), fb[num].to_numpy(float)
    changed = moved(xa, xb)

    def words(f, cols):  # text cells, a missing one as "" (a column of no text reads as float NaN)
        return f[cols].astype(str).fillna("")

    differ = changed.any(axis=1) | (words(fa, text) != words(fb, text)).any(axis=1).to_numpy()
    outcome = (words(fa, ["success", "failure_reason"]) != words(fb, ["success", "failure_reason"])).any(axis=1)
    return {"n": len(fa), "n_differ": int(differ.sum()),
            "max_abs_diff": float(np.nanmax(np.where(changed, np.abs(xa - xb), 0.0))) if num else 0.0,
            "outcomes_differ": int(outcome.sum())}


def compare_collections(a: Path, b: Path) -> dict:
    """Episode files of two collections of one task: how many differ in any array, the largest
    |difference| of the recorded state, how many of the second's failed, and the reference trials
    whose feature differs."""
    files = sorted(p.relative_to(a) for p in a.rglob("*.npz"))
    if not files:
        raise StageError(f"no episodes under {a}")
    differ, worst, failed = 0, 0.0, 0
    for rel in files:
        if not (b / rel).exists():
            raise StageError(f"{b / rel} is missing: the two collections do not hold the same episodes")
        with np.load(a / rel) as x, np.load(b / rel) as y:
            failed += int(not bool(y["success"]))
            same = x.files == y.files and all(np.array_equal(x[k], y[k]) for k in x.files)
            if not same:
                differ += 1
                sa, sb = x["state"].astype(float), y["state"]
                worst = max(worst, float(np.max(np.abs(sa - sb)))) if sa.shape == sb.shape else float("inf")
    ref_n, ref_differ = features_differ(a / "reference" / "features.csv", b / "reference" / "features.csv")
    return {"n": len(files), "n_differ": differ, "max_abs_diff": worst, "failed": failed,
            "ref_n": ref_n, "ref_differ": ref_differ}


def features_differ(a: Path, b: Path) -> tuple[int, int]:
    """Two reference features.csv files: their trials, and how many differ in any number."""
    fa, fb = pd.read_csv(a), pd.read_csv(b)
    if fa.shape != fb.shape:
        raise StageError(f"{a} and {b} do not hold the same trials")
    num = fa.select_dtypes("number").columns
    return len(fa), int(moved(fa[num], fb[num]).any(axis=1).sum())


def tracking_differ(a: Path, b: Path) -> tuple[int, int]:
    """Two tracking.json files (the collection's tracking statistics over its successful demos):
    their numbers, and how many differ."""
    ta, tb = json.loads(a.read_text()), json.loads(b.read_text())
    if ta.keys() != tb.keys():
        raise StageError(f"{a} and {b} do not hold the same statistics")
    return len(ta), sum(ta[k] != tb[k] for k in ta)


def measure(jobs: int, sets: dict[str, dict[str, str]] | None = None) -> pd.DataFrame:
    """The table's rows under `sets` (default: every setting of this host; {'default': {}} gives
    only the committed rows)."""
    sets = settings() if sets is None else sets
    hashes = {name: run_probe(extra) for name, extra in sets.items()} if len(sets) > 1 else {}
    rows = []

    def row(kind, task, what, setting, n, n_differ, max_abs_diff=np.nan, failed=np.nan, outcomes_differ=np.nan):
        rows.append(dict(kind=kind, task=task, what=what, setting=setting, same=n_differ == 0, n=n,
                         n_differ=n_differ, max_abs_diff=max_abs_diff, failed=failed,
                         outcomes_differ=outcomes_differ, where=(FUNCTIONS if kind == "function" else COMPARED)[what]))

    for name in sets:
        if name != "default":
            for fn, h in hashes[name].items():
                row("function", "", fn, name, 1, int(h != hashes["default"][fn]))
    with tempfile.TemporaryDirectory(prefix="host_kernels_") as tmp:
        work = [(name, task) for name in sets for task in TASKS]

        def run(w):  # one setting's collection or rollouts of one task
            stage, name, task = w
            if stage == "collect":
                return collect(sets[name], Path(tmp) / name, task)
            return roll_out(sets[name], Path(tmp) / name / "rollouts", task)
        jobs_all = [(stage, name, task) for stage in ("collect", "roll_out") for name, task in work]
        with ThreadPoolExecutor(max_workers=jobs) as pool:
            results = dict(zip(jobs_all, pool.map(run, jobs_all)))
        done = {(name, task): results[("collect", name, task)] for name, task in work}
        rolled = {(name, task): results[("roll_out", name, task)] for name, task in work}
        for task in TASKS:  # this host's collection against the committed one (the training host's)
            here = done[("default", task)]
            if (COMMITTED / task / "reference" / "features.csv").exists():
                row("collection", task, "reference_features", "committed",
                    *features_differ(COMMITTED / task / "reference" / "features.csv",
                                     here / "reference" / "features.csv"))
            if (COMMITTED / task / "tracking.json").exists():
                row("collection", task, "tracking", "committed",
                    *tracking_differ(COMMITTED / task / "tracking.json", here / "tracking.json"))
        for name, task in work:
            if name != "default":
                c = compare_collections(done[("default", task)], done[(name, task)])
                row("collection", task, "episodes", name, c["n"], c["n_differ"], c["max_abs_diff"],
                    c["failed"])
                row("collection", task, "reference_features", name, c["ref_n"], c["ref_differ"])
        for task in TASKS:  # this host's rollouts against the committed ones, then each setting's
            committed = CHECKPOINTS / "rollouts" / task / ROLLOUT_MODEL / "rollouts.csv"
            if committed.exists():
                c = compare_rollouts(committed, rolled[("default", task)])
                row("rollout", task, "starts", "committed", c["n"], c["n_differ"], c["max_abs_diff"],
                    outcomes_differ=c["outcomes_differ"])
            for name in sets:
                if name != "default":
                    c = compare_rollouts(rolled[("default", task)], rolled[(name, task)])
                    row("rollout", task, "starts", name, c["n"], c["n_differ"], c["max_abs_diff"],
                        outcomes_differ=c["outcomes_differ"])
    return pd.DataFrame(rows, columns=COLUMNS[:-1]).assign(host=machine())


def markdown(df: pd.DataFrame) -> str:
    head = ["kind", "task", "what", "setting", "same bits?", "differing (of)", "largest |difference|",
            "episodes failed", "outcomes differing", "where"]
    rows = [[r.kind, "" if pd.isna(r.task) else r.task, r.what, r.setting, "yes" if r.same else "no",
             f"{r.n_differ} of {r.n}", "" if np.isnan(r.max_abs_diff) else f"{r.max_abs_diff:.3g}",
             "" if np.isnan(r.failed) else f"{r.failed:.0f}",
             "" if np.isnan(r.outcomes_differ) else f"{r.outcomes_differ:.0f}", r.where]
            for r in df.itertuples()]
    return tables.markdown(
        "Which CPU-dispatched kernels reach the simulation on this host", head, rows,
        f"Generated by scripts/host_kernels.py on {df['host'].iloc[0]}. Settings, each against the "
        f"host's own kernels: numpy_baseline sets NPY_DISABLE_CPU_FEATURES to every numpy dispatch "
        f"target this CPU supports (numpy's baseline kernels); openblas_baseline sets "
        f"OPENBLAS_CORETYPE={PRESCOTT} (OpenBLAS's SSE3 kernels); glibc_baseline sets "
        f"GLIBC_TUNABLES={GLIBC_MASK} (the C library's libm without its FMA kernels: numpy's float64 "
        f"sin, cos, exp and arctan2 call it here, and MuJoCo does); committed compares this host's "
        f"collection under its own kernels with the committed collection, made on the host that "
        f"trained the committed weights. Function rows: each numpy call of the 2 ms loop on fixed "
        f"inputs. Collection rows: 01_collect.py (cpu profile, seed 0) of each task, file by file; "
        f"the difference is in the recorded float32 state. Rollout rows: 04_rollout.py of the "
        f"committed {ROLLOUT_MODEL} weights on the first {ROLLOUT_STARTS} independent starts of each task, "
        f"record by record (committed: against the committed rollouts.csv); the difference is the "
        f"largest of any recorded number (a feature, a grasp height). A call that keeps its bits here can "
        f"still round otherwise on a CPU with kernels this one lacks (numpy's float64 exp, for one, "
        f"has an AVX-512 kernel of its own).")


def check(jobs: int) -> int:
    """Does this host collect and roll out the committed bits? Prints the rows and a verdict; 0 if
    every compared number is the same, 1 if not."""
    df = measure(jobs, {"default": {}})
    if df.empty:
        raise StageError(f"no committed collection or rollouts under {CHECKPOINTS} to compare with")
    for r in df.itertuples():
        flips = "" if np.isnan(r.outcomes_differ) else f", {r.outcomes_differ:.0f} outcome(s)"
        print(f"{r.task}, {COMPARED[r.what]}: {r.n_differ} of {r.n} differ{flips}")
    host = df["host"].iloc[0]
    if df["same"].all():
        print(f"host_kernels: this host ({host}) collects and rolls out the committed bits; "
              "--from-checkpoints should reproduce the committed tables byte for byte")
        return 0
    rolled = df[df["kind"] == "rollout"]
    print(f"host_kernels: this host ({host}) computes other bits than the committed host "
          f"({rolled['outcomes_differ'].sum():.0f} of {rolled['n'].sum():.0f} rollout outcomes differ): "
          "expect the wiping features and MDEs of --from-checkpoints to move in their last digits, "
          "and a retraining to give other weights (docs/RESULTS.md, The run)")
    return 1


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tables", type=Path, default=Path("results/cpu/tables"))
    ap.add_argument("--jobs", type=int, default=2, help="collections and rollouts run at once (default 2)")
    ap.add_argument("--check", action="store_true",
                    help="only collect and roll out under this host's kernels and compare with the committed "
                         "files (about 1 min); writes nothing, exits 1 where they differ")
    ap.add_argument("--probe", action="store_true", help=argparse.SUPPRESS)  # the child's mode
    a = ap.parse_args(argv)
    if a.probe:
        print(json.dumps(probe()))
        return
    if a.jobs < 1:
        raise StageError(f"--jobs must be at least 1, got {a.jobs}")
    if a.check:
        sys.exit(check(a.jobs))
    df = measure(a.jobs)
    write_csv(a.tables / "host_kernels.csv", df)
    write_text(a.tables / "host_kernels.md", markdown(df))
    print((a.tables / "host_kernels.md").read_text())


if __name__ == "__main__":
    run_stage(main)
