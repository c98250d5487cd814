"""The evaluated weights (common/learn/averaging.py, 03_train.py --snapshots/--weights/--lr-schedule):
the EMA and the snapshot mean against hand computations on a toy model, the decaying lr, and a
training that tracks them leaving its last iterate bit for bit alone; a decayed run forked from
a constant-rate checkpoint equals one decayed from the start."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch

ROOT = Path(__file__).resolve().parent.parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from common.learn import averaging  # noqa: E402
from common.learn.dataset import dataset_path, save_dataset  # noqa: E402
from common.io import StageError  # noqa: E402
from test_train import config, synthetic_dataset, train_stage  # noqa: E402


class Toy(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.lin = torch.nn.Linear(2, 1)
        self.register_buffer("count", torch.zeros((), dtype=torch.int64))


def set_weights(net: Toy, value: float, count: int) -> None:
    with torch.no_grad():
        net.lin.weight.fill_(value)
        net.lin.bias.fill_(-value)
    net.count.fill_(count)


def test_ema_of_known_weights_is_the_closed_form():
    net = Toy()
    set_weights(net, 1.0, 0)
    tau = 4.0
    ema = averaging.EMA(net, tau)
    values = [2.0, -1.0, 0.5, 3.0, 3.0]
    for t, v in enumerate(values, 1):
        set_weights(net, v, t)
        ema.update(net)
    r = 1 / tau  # e_T = (1-r)^T e_0 + sum_t r (1-r)^(T-t) w_t
    want = (1 - r) ** len(values) * 1.0 + sum(r * (1 - r) ** (len(values) - t) * v
                                             for t, v in enumerate(values, 1))
    state = ema.state_dict()
    assert state["lin.weight"].flatten().tolist() == pytest.approx([want, want], abs=1e-6)
    assert state["lin.bias"].item() == pytest.approx(-want, abs=1e-6)
    assert state["count"].item() == len(values)  # integer buffers are copied, not averaged
    assert want != pytest.approx(values[-1])  # the average is not the last iterate
    other = averaging.EMA(Toy(), tau)
    other.load_state_dict(state)
    assert torch.equal(other.state_dict()["lin.weight"], state["lin.weight"])
    with pytest.raises(ValueError):
        averaging.EMA(net, 0.5)


def test_mean_state_is_the_entrywise_mean():
    states = []
    for v in (1.0, 2.0, 6.0):
        net = Toy()
        set_weights(net, v, int(v))
        states.append({k: t.clone() for k, t in net.state_dict().items()})
    mean = averaging.mean_state(states)
    assert mean["lin.weight"].tolist() == [[3.0, 3.0]] and mean["lin.bias"].item() == -3.0
    assert mean["lin.weight"].dtype == torch.float32 and mean["count"].item() == 6  # the last's
    with pytest.raises(ValueError):
        averaging.mean_state([states[0], {"lin.weight": states[1]["lin.weight"]}])
    with pytest.raises(ValueError):
        averaging.mean_state([])


def test_linear_tail_is_exactly_constant_before_its_start_then_falls_to_zero():
    budget = 3200
    start = averaging.decay_start(budget)
    assert start == 2560 == int(0.8 * budget)
    assert all(averaging.lr_factor("linear_tail", s, budget) == 1.0 for s in range(start))
    tail = [averaging.lr_factor("linear_tail", s, budget) for s in range(start, budget)]
    assert tail[0] == 1.0 and tail[-1] == pytest.approx(1 / (budget - start))
    assert all(a > b for a, b in zip(tail, tail[1:]))
    assert all(averaging.lr_factor("constant", s, budget) == 1.0 for s in range(budget))
    assert averaging.schedules_agree("constant", "linear_tail", start, budget)
    assert not averaging.schedules_agree("constant", "linear_tail", start + 1, budget)
    assert averaging.ema_tau(budget) == 320
    with pytest.raises(ValueError):
        averaging.lr_factor("cosine", 0, budget)


def _weights(path: Path) -> dict:
    return torch.load(path, weights_only=True)


def _equal(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_training_with_snapshots_and_averages(tmp_path, capsys):
    ds = synthetic_dataset()
    runs = {}
    for name in ("plain", "tracked", "decayed", "forked"):
        save_dataset(dataset_path(tmp_path / name, "wiping"), ds)
        runs[name] = tmp_path / name
    out = lambda name: runs[name] / "checkpoints" / "wiping" / "act"  # noqa: E731
    kw = dict(model="act", steps=10)
    train_stage.main(config(runs["plain"], weights="last", **kw))
    train_stage.main(config(runs["tracked"], snapshots=10, weights="mean", **kw))
    plain, tracked = _weights(out("plain") / "model.pt"), _weights(out("tracked") / "model.pt")
    # tracking the EMA and saving snapshots leaves the trajectory alone
    assert _equal(plain["state_dict"], tracked["state_dict"])
    assert "ema" not in plain and "ema" in tracked
    snaps = sorted(p.name for p in (out("tracked") / "snapshots").glob("step_*.pt"))
    assert snaps == [f"step_{s:05d}.pt" for s in range(1, 11)]
    # weights.pt holds the mean of the last four snapshots; latents.json is computed from it
    w = _weights(out("tracked") / "weights.pt")
    assert w["evaluated_weights"] == "mean" and "ema" not in w and "optimizer" not in w
    four = [_weights(out("tracked") / "snapshots" / f"step_{s:05d}.pt")["state_dict"] for s in (7, 8, 9, 10)]
    assert _equal(w["state_dict"], averaging.mean_state(four))
    assert not _equal(w["state_dict"], tracked["state_dict"])
    assert train_stage.weights_kind(out("plain") / "weights.pt") == "last"
    last_lat = json.loads((out("tracked") / "latents_last.json").read_text())
    assert last_lat == json.loads(json.dumps(last_lat)) and set(last_lat["per_dim"]) == {"z1", "z2", "z3"}
    assert not (out("plain") / "latents_last.json").exists()  # the last iterate is the evaluated
    moved = train_stage.latents_moved({"per_dim": {"z1": {"kl": 0.01}, "z2": {"kl": 0.5}}},
                                      {"per_dim": {"z1": {"kl": 0.3}, "z2": {"kl": 0.05}}})
    assert moved[0].startswith("z1 opens") and moved[1].startswith("z2 closes")
    # asking for other weights of a finished run rewrites weights.pt and latents.json, no training
    # (and latents_last.json, as a run that ends there writes it); a run that saves no snapshots
    # takes a checkpoint that saved them (they only add files)
    lat_mean = (out("tracked") / "latents.json").read_text()
    (out("tracked") / "latents_last.json").unlink()
    capsys.readouterr()
    train_stage.main(config(runs["tracked"], weights="ema", **kw))
    assert "finished checkpoint (step 10) exists, skipping" in capsys.readouterr().out
    w = _weights(out("tracked") / "weights.pt")
    assert w["evaluated_weights"] == "ema" and _equal(w["state_dict"], tracked["ema"])
    assert _weights(out("tracked") / "model.pt")["step"] == 10
    assert json.loads((out("tracked") / "latents.json").read_text()) != json.loads(lat_mean)
    assert json.loads((out("tracked") / "latents_last.json").read_text()) == last_lat
    train_stage.main(config(runs["tracked"], snapshots=10, weights="ema", check_latents=True, **kw))
    # a decayed lr forked at its start from a constant-rate checkpoint = decayed from the start
    train_stage.main(config(runs["decayed"], snapshots=10, lr_schedule="linear_tail", **kw))
    train_stage.main(config(runs["forked"], snapshots=10, stop_at=8, **kw))
    subprocess.run([sys.executable, str(ROOT / "scripts" / "fork_run.py"), str(runs["forked"]),
                    str(tmp_path / "fork2"), "--task", "wiping", "--model", "act", "--step", "8"],
                   check=True, capture_output=True)
    train_stage.main(config(tmp_path / "fork2", snapshots=10, lr_schedule="linear_tail",
                            resume=True, **kw))
    decayed, forked = _weights(out("decayed") / "model.pt"), _weights(
        tmp_path / "fork2" / "checkpoints" / "wiping" / "act" / "model.pt")
    assert _equal(decayed["state_dict"], forked["state_dict"]) and _equal(decayed["ema"], forked["ema"])
    assert not _equal(decayed["state_dict"], tracked["state_dict"])  # the lr did decay


def test_a_training_continued_to_a_longer_budget_is_that_budget_s_run(tmp_path, capsys):
    """The step-budget pilot (paper.CHOICES["step_budget"]): a finished constant-lr training forked
    with --budget and resumed with --ema-tau = its own time constant equals, bit for bit, a run of
    the longer budget with that time constant; without --ema-tau the EMA's settings differ and the
    fork is retrained, not silently continued under another time constant."""
    ds = synthetic_dataset()
    for name in ("short", "long"):
        save_dataset(dataset_path(tmp_path / name, "wiping"), ds)
    fork = [sys.executable, str(ROOT / "scripts" / "fork_run.py"), str(tmp_path / "short"),
            str(tmp_path / "ext"), "--task", "wiping", "--model", "act", "--step", "20", "--budget", "40"]
    train_stage.main(config(tmp_path / "short", model="act", steps=20, weights="ema"))
    train_stage.main(config(tmp_path / "long", model="act", steps=40, weights="ema", ema_tau=2.0))
    subprocess.run(fork, check=True, capture_output=True)
    ext_dir = tmp_path / "ext" / "checkpoints" / "wiping" / "act"
    forked = _weights(ext_dir / "model.pt")
    assert forked["config"]["ema_tau"] == averaging.ema_tau(20) == 2.0 and forked["budget"] == 40
    capsys.readouterr()
    train_stage.main(config(tmp_path / "ext", model="act", steps=40, weights="ema", ema_tau=2.0,
                            resume=True))
    out = capsys.readouterr().out
    assert "resuming at step 20/40" in out
    # no terminal here, so each save (every budget/20 = 2 steps) says where the training is
    assert "saved step 22/40," in out and "min left" in out and "saved step 40/40" not in out
    long_ = _weights(tmp_path / "long" / "checkpoints" / "wiping" / "act" / "model.pt")
    ext = _weights(ext_dir / "model.pt")
    assert ext["step"] == long_["step"] == 40
    assert _equal(long_["state_dict"], ext["state_dict"]) and _equal(long_["ema"], ext["ema"])
    assert not _equal(ext["ema"], ext["state_dict"])  # the EMA is not the last iterate
    w = _weights(ext_dir / "weights.pt")
    assert w["evaluated_weights"] == "ema" and _equal(w["state_dict"], long_["ema"])
    # the fork's EMA time constant is part of its settings: the default (a tenth of 40) retrains
    shutil.rmtree(tmp_path / "ext")
    subprocess.run(fork, check=True, capture_output=True)
    capsys.readouterr()
    train_stage.main(config(tmp_path / "ext", model="act", steps=40, weights="ema", resume=True,
                            stop_at=21))
    assert "retraining" in capsys.readouterr().out
    # only a longer budget can be asked for
    proc = subprocess.run(fork[:3] + [str(tmp_path / "ext3")] + fork[4:-1] + ["10"],
                          capture_output=True, text=True)
    assert proc.returncode != 0 and "must exceed" in proc.stderr and "Traceback" not in proc.stderr
    with pytest.raises(StageError, match="--ema-tau"):
        config(tmp_path, ema_tau=0.5)


def test_bad_requests_are_one_line_errors(tmp_path, capsys):
    with pytest.raises(StageError, match="--snapshots 10"):
        config(tmp_path, weights="mean", snapshots=5)
    with pytest.raises(StageError):
        config(tmp_path, lr_schedule="cosine")
    ds = synthetic_dataset()
    save_dataset(dataset_path(tmp_path, "wiping"), ds)
    train_stage.main(config(tmp_path, model="act", steps=10, snapshots=10, stop_at=9))
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "fork_run.py"), str(tmp_path),
                           str(tmp_path / "f"), "--task", "wiping", "--model", "act", "--step", "2"],
                          capture_output=True, text=True)
    assert proc.returncode != 0 and "--stop-at 2" in proc.stderr and "Traceback" not in proc.stderr
    # a checkpoint past the decay start is not resumed under the decaying lr: retrained
    capsys.readouterr()
    train_stage.main(config(tmp_path, model="act", steps=10, snapshots=10, lr_schedule="linear_tail",
                            resume=True))
    assert "retraining" in capsys.readouterr().out
    # a decayed training cannot be continued to a longer budget (its lr depends on the budget)
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "fork_run.py"), str(tmp_path),
                           str(tmp_path / "g"), "--task", "wiping", "--model", "act", "--step", "10",
                           "--budget", "20"], capture_output=True, text=True)
    assert proc.returncode != 0 and "constant-lr" in proc.stderr and "Traceback" not in proc.stderr


def test_a_weights_file_of_other_weights_is_refused(tmp_path):
    """A committed weights.pt (no model.pt) that holds other weights than the run evaluates is
    refused, not checked or used as if it were the chosen ones."""
    save_dataset(dataset_path(tmp_path, "wiping"), synthetic_dataset())
    train_stage.main(config(tmp_path, model="act", steps=10, snapshots=10, weights="mean"))
    (tmp_path / "checkpoints" / "wiping" / "act" / "model.pt").unlink()  # as in a fresh clone
    train_stage.main(config(tmp_path, model="act", steps=10, snapshots=10, weights="mean",
                            check_latents=True))
    with pytest.raises(StageError, match="holds the mean weights"):
        train_stage.main(config(tmp_path, model="act", steps=10, check_latents=True))


def test_the_snapshot_shares_the_docs_name_are_where_a_study_training_saves():
    budget = 3200
    assert [100 * s / budget for s in averaging.snapshot_steps(averaging.SNAPSHOTS, budget)] \
        == list(averaging.SNAPSHOT_PCTS)
