"""03_train.py on a tiny synthetic WindowDataset: artefacts, resume == uninterrupted, skip, CLI."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # import common/ from the checkout

from common import paper  # noqa: E402
from common.learn import models  # noqa: E402
from common.learn.dataset import WindowDataset, dataset_path, save_dataset  # noqa: E402
from common.io import StageError, load_script  # noqa: E402

train_stage = load_script(ROOT / "03_train.py", "train_stage")
W = paper.WINDOW


def synthetic_dataset(task="wiping", n_episodes=4, length=90, seed=0) -> WindowDataset:
    """Episodes whose speed follows label 1 and offset follows label 2 (so latents can separate)."""
    rng = np.random.default_rng(seed)
    states, row_ep, starts, episode, labels = [], [], [], [], []
    row = 0
    for e in range(n_episodes):
        y = np.array([paper.WEAK_LABEL_LEVELS[e % 3], paper.WEAK_LABEL_LEVELS[(e // 3) % 3]])
        t = np.arange(length)[:, None] * (0.05 + 0.1 * y[0])
        s = np.sin(t + np.arange(paper.STATE_DIM)) + y[1] + 0.01 * rng.normal(size=(length, 24))
        states.append(s.astype(np.float32))
        row_ep.append(np.full(length, e))
        for k in range(0, length - W + 1, 4):
            starts.append(row + k), episode.append(e), labels.append(y)
        row += length
    states = np.concatenate(states)
    episode = np.array(episode, np.int64)
    return WindowDataset(task=task, states=states, starts=np.array(starts, np.int64),
                         episode=episode, labels=np.array(labels, np.float32),
                         is_train=episode != n_episodes - 1, mean=states.mean(0),
                         std=states.std(0), label_names=paper.DIRECTIVES[task], window=W,
                         stride=4, meta={"seed": seed}, row_episode=np.concatenate(row_ep))


def config(tmp_path, **kw) -> "train_stage.TrainConfig":
    base = dict(run_dir=str(tmp_path), profile="smoke", task="wiping", model="act_proposed",
                steps=4, batch_size=8, save_every=2, log_every=1, val_every=2, device="cpu", jobs=1)
    base.update(kw)
    return train_stage.TrainConfig(**base)


@pytest.fixture(scope="module")
def ds():
    return synthetic_dataset()


@pytest.mark.filterwarnings("ignore:An input array is constant")  # scipy, on the constant label
def test_training_writes_self_describing_artefacts(tmp_path):
    # two validation episodes with different physical labels, so the Spearman is defined
    ds = synthetic_dataset(n_episodes=6)
    ds = dataclasses.replace(ds, is_train=ds.episode < 4)
    save_dataset(dataset_path(tmp_path, "wiping"), ds)
    cfg = config(tmp_path)
    train_stage.main(cfg)
    out = tmp_path / "checkpoints" / "wiping" / "act_proposed"
    for name in ("model.pt", "weights.pt", "log.jsonl", "curves.png", "latents.png", "latents.json"):
        assert (out / name).exists(), name
    ckpt = torch.load(out / "model.pt", weights_only=True)
    assert ckpt["step"] == ckpt["budget"] == 4 and ckpt["seed"] == 0
    assert ckpt["label_names"] == list(paper.DIRECTIVES["wiping"])
    np.testing.assert_array_equal(ckpt["mean"].numpy(), ds.mean)
    rows = [json.loads(line) for line in (out / "log.jsonl").read_text().splitlines()]
    assert {r["split"] for r in rows} == {"train", "val"}
    assert all({"rec", "kl", "modi", "total"} <= set(r) for r in rows)
    lat = json.loads((out / "latents.json").read_text())
    assert set(lat) == {"z1", "z2", "per_dim"} and "per_level" in lat["z1"]
    assert set(lat["per_dim"]) == {"z1", "z2", "z3"}
    for dim in lat["per_dim"].values():  # KL and sigma per dim, Spearman against every directive
        assert dim["kl"] >= 0 and dim["sigma"] > 0
        assert set(dim["spearman"]) == set(paper.DIRECTIVES["wiping"])
    # The Spearman, KL and sigma in the file against an independent recomputation from the saved
    # weights: mu and logvar of the encoder on the validation windows, scipy's spearmanr.
    from scipy.stats import spearmanr
    _, net = models.load_checkpoint(out / "weights.pt")
    _, val_idx = train_stage.split_indices(cfg, ds)
    A = torch.stack([torch.from_numpy((ds.states[s:s + W] - ds.mean) / ds.std) for s in ds.starts[val_idx]])
    with torch.no_grad():
        mu, logvar = (t.numpy().astype(np.float64) for t in net.eval().encode(A.float()))
    y = ds.labels[val_idx]
    for k in range(3):
        for j, d in enumerate(paper.DIRECTIVES["wiping"]):
            want = spearmanr(mu[:, k], y[:, j]).statistic
            assert lat["per_dim"][f"z{k + 1}"]["spearman"][d] == pytest.approx(want, abs=1e-6, nan_ok=True)
            assert np.isfinite(want) or d == "temporal"  # the temporal label is constant there
        kl = 0.5 * np.mean(mu[:, k] ** 2 + np.exp(logvar[:, k]) - 1 - logvar[:, k])
        assert lat["per_dim"][f"z{k + 1}"]["kl"] == pytest.approx(kl, rel=1e-4, abs=1e-7)
        assert lat["per_dim"][f"z{k + 1}"]["sigma"] == pytest.approx(np.exp(0.5 * logvar[:, k]).mean(), rel=1e-5)
    assert isinstance(lat["z1"]["dead_at_init"], bool)
    policy = models.load_policy(out / "weights.pt")  # weights only: all a rollout needs
    assert policy.predict(ds.states[:3], np.zeros((3, 3), np.float32)).shape == (3, W, 24)
    assert "optimizer" not in torch.load(out / "weights.pt", weights_only=True)


def test_every_model_gets_latents_and_check_latents_catches_an_edit(tmp_path, ds, capsys):
    save_dataset(dataset_path(tmp_path, "wiping"), ds)
    train_stage.main(config(tmp_path, model="cvae_lstm", steps=2))
    out = tmp_path / "checkpoints" / "wiping" / "cvae_lstm"
    lat = json.loads((out / "latents.json").read_text())
    assert set(lat) == {"per_dim"} and set(lat["per_dim"]) == {"z1", "z2", "z3"}  # a baseline
    (out / "model.pt").unlink()  # as in a fresh clone: the committed weights only
    train_stage.main(config(tmp_path, model="cvae_lstm", steps=2, check_latents=True))
    assert "latents.json matches the weights" in capsys.readouterr().out
    lat["per_dim"]["z2"]["kl"] *= 1.01
    (out / "latents.json").write_text(json.dumps(lat))
    with pytest.raises(StageError, match="z2.kl"):
        train_stage.main(config(tmp_path, model="cvae_lstm", steps=2, check_latents=True))


def test_finished_checkpoint_is_skipped_and_unfinished_needs_resume(tmp_path, ds, capsys):
    save_dataset(dataset_path(tmp_path, "wiping"), ds)
    train_stage.main(config(tmp_path, model="act", steps=2))
    capsys.readouterr()
    train_stage.main(config(tmp_path, model="act", steps=2))
    assert "skipping" in capsys.readouterr().out
    train_stage.main(config(tmp_path, model="act", steps=4, stop_at=2, force=True))
    with pytest.raises(StageError, match="--resume"):
        train_stage.main(config(tmp_path, model="act", steps=4))


def test_a_checkpoint_of_other_data_is_retrained_not_resumed(tmp_path, ds, capsys):
    """New demos (here: one state value moved) change the dataset a resumed or finished
    checkpoint was trained on; 03_train retrains instead of continuing on the new data."""
    save_dataset(dataset_path(tmp_path, "wiping"), ds)
    train_stage.main(config(tmp_path, model="act", steps=4, stop_at=2))
    states = ds.states.copy()
    states[0, 0] += 1.0
    changed = dataclasses.replace(ds, states=states, mean=states.mean(0), std=states.std(0))
    save_dataset(dataset_path(tmp_path, "wiping"), changed)
    capsys.readouterr()
    train_stage.main(config(tmp_path, model="act", steps=4, resume=True))
    out = capsys.readouterr().out
    assert "trained on other data" in out and "resuming" not in out
    ckpt = torch.load(tmp_path / "checkpoints/wiping/act/model.pt", weights_only=True)
    assert ckpt["step"] == 4 and torch.equal(ckpt["mean"], torch.from_numpy(changed.mean))
    train_stage.main(config(tmp_path, model="act", steps=4))  # same data now: skipped
    assert "skipping" in capsys.readouterr().out


@pytest.mark.parametrize("model", ["act_proposed", "cvae_lstm"])
def test_resume_is_bit_identical_to_uninterrupted(tmp_path, ds, model):
    kw = dict(model=model, steps=5, save_every=2)
    if model == "cvae_lstm":
        kw.update(batch_size=4, steps=3, save_every=1)
    for run in ("full", "split"):
        save_dataset(dataset_path(tmp_path / run, "wiping"), ds)
    train_stage.main(config(tmp_path / "full", **kw))
    train_stage.main(config(tmp_path / "split", stop_at=2, **kw))
    train_stage.main(config(tmp_path / "split", resume=True, **kw))
    a, b = (torch.load(tmp_path / r / "checkpoints/wiping" / model / "model.pt", weights_only=True)
            for r in ("full", "split"))
    assert a["step"] == b["step"] == kw["steps"]
    assert all(torch.equal(a["state_dict"][k], b["state_dict"][k]) for k in a["state_dict"])
    logs = [(tmp_path / r / "checkpoints/wiping" / model / "log.jsonl").read_text()
            for r in ("full", "split")]
    assert logs[0] == logs[1]


def test_a_resume_inside_a_log_window_logs_what_the_uninterrupted_run_logs(tmp_path, ds):
    """Stopped at step 2 of a 3-step train-loss window: the resumed run's mean over steps 1-3 is the
    uninterrupted run's (the window's running sums travel in model.pt, not into weights.pt)."""
    kw = dict(model="act_proposed", steps=6, save_every=2, log_every=3)
    for run in ("full", "split"):
        save_dataset(dataset_path(tmp_path / run, "wiping"), ds)
    train_stage.main(config(tmp_path / "full", **kw))
    train_stage.main(config(tmp_path / "split", stop_at=2, **kw))
    train_stage.main(config(tmp_path / "split", resume=True, **kw))
    out = [tmp_path / r / "checkpoints/wiping/act_proposed" for r in ("full", "split")]
    logs = [(d / "log.jsonl").read_text() for d in out]
    assert '"step": 3, "split": "train"' in logs[0] and logs[0] == logs[1]
    assert "train_acc" in torch.load(out[1] / "model.pt", weights_only=True)
    assert "train_acc" not in torch.load(out[1] / "weights.pt", weights_only=True)


def test_same_seed_same_training(tmp_path, ds):
    for run in ("a", "b"):
        save_dataset(dataset_path(tmp_path / run, "wiping"), ds)
        train_stage.main(config(tmp_path / run, steps=2, seed=3))
    a, b = (torch.load(tmp_path / r / "checkpoints/wiping/act_proposed/model.pt",
                       weights_only=True)["state_dict"] for r in ("a", "b"))
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_batch_seed_sets_the_batch_order_apart_from_the_weights_seed(tmp_path, ds, capsys):
    """--batch-seed seed+1 is the default run bit for bit; another batch seed changes the batch
    order and the training; a checkpoint of another seed or batch order is retrained."""
    def train(run, **kw):
        save_dataset(dataset_path(tmp_path / run, "wiping"), ds)
        train_stage.main(config(tmp_path / run, model="act", steps=3, seed=3, **kw))
        return torch.load(tmp_path / run / "checkpoints/wiping/act/model.pt", weights_only=True)
    default, same, other = train("default"), train("same", batch_seed=4), train("other", batch_seed=9)
    assert default["config"]["batch_seed"] == 4
    assert "; torch " in default["machine"]  # the CPU and torch build: they move the last bits
    assert all(torch.equal(default["state_dict"][k], same["state_dict"][k]) for k in default["state_dict"])
    assert not all(torch.equal(default["state_dict"][k], other["state_dict"][k])
                   for k in default["state_dict"])
    assert torch.equal(default["rng"]["data"]["perm"], same["rng"]["data"]["perm"])
    assert not torch.equal(default["rng"]["data"]["perm"], other["rng"]["data"]["perm"])
    capsys.readouterr()
    for kw in (dict(seed=3, batch_seed=9), dict(seed=4, batch_seed=4)):
        train_stage.main(config(tmp_path / "default", model="act", steps=3, resume=True, **kw))
        out = capsys.readouterr().out
        assert "other settings (seeds" in out and "skipping" not in out
    with pytest.raises(StageError, match="batch-seed"):
        config(tmp_path, batch_seed=-2)


def test_act_dropout_flag_reaches_the_model_and_its_checkpoint(tmp_path, ds, capsys):
    """--act-dropout sets ACT's transformer dropout (the profile's 0 by default, the paper
    profile's 0.1), trains another net, and a checkpoint of the other dropout is retrained."""
    assert train_stage.model_args(config(tmp_path), "act")["dropout"] == 0.0
    assert train_stage.model_args(config(tmp_path, act_dropout=0.1), "act")["dropout"] == 0.1
    assert train_stage.model_args(config(tmp_path, profile="paper"), "act")["dropout"] == paper.ACT_DROPOUT
    assert "dropout" not in train_stage.model_args(config(tmp_path, act_dropout=0.1), "cvae_lstm")

    def train(run, **kw):
        save_dataset(dataset_path(tmp_path / run, "wiping"), ds)
        train_stage.main(config(tmp_path / run, model="act", steps=3, **kw))
        return torch.load(tmp_path / run / "checkpoints/wiping/act/model.pt", weights_only=True)
    off, on = train("off"), train("on", act_dropout=0.1)
    assert on["model_args"]["dropout"] == 0.1 and off["model_args"]["dropout"] == 0.0
    assert not all(torch.equal(off["state_dict"][k], on["state_dict"][k]) for k in off["state_dict"])
    capsys.readouterr()
    train_stage.main(config(tmp_path / "off", model="act", steps=3, resume=True, act_dropout=0.1))
    assert "skipping" not in capsys.readouterr().out
    with pytest.raises(StageError, match="act-dropout"):
        config(tmp_path, act_dropout=1.0)


def test_cli_smoke_and_missing_dataset(tmp_path, ds):
    save_dataset(dataset_path(tmp_path, "pick_and_place"), synthetic_dataset("pick_and_place"))
    run = subprocess.run([sys.executable, str(ROOT / "03_train.py"), "--profile", "smoke",
                          "--run-dir", str(tmp_path), "--task", "pick_and_place",
                          "--model", "act_proposed", "--batch-size", "8"],
                         capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert run.returncode == 0, run.stderr
    assert "03_train:" in run.stdout and "pick_and_place/act_proposed" in run.stdout
    run = subprocess.run([sys.executable, str(ROOT / "03_train.py"), "--profile", "smoke",
                          "--run-dir", str(tmp_path), "--task", "wiping"],
                         capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert run.returncode == 2 and "missing dataset" in run.stderr
    assert "Traceback" not in run.stderr


def test_fused_and_compiled_requests_fall_back_to_the_plain_path_without_cuda(tmp_path, ds, capsys):
    if torch.cuda.is_available():
        pytest.skip("this checks the fallback on a machine without CUDA")
    for run, kw in (("plain", {}), ("asked", dict(fused_adam=True, compile="reduce-overhead"))):
        save_dataset(dataset_path(tmp_path / run, "wiping"), ds)
        train_stage.main(config(tmp_path / run, steps=2, seed=1, **kw))
    assert "applies to CUDA only" in capsys.readouterr().out
    a, b = (torch.load(tmp_path / r / "checkpoints/wiping/act_proposed/model.pt",
                       weights_only=True) for r in ("plain", "asked"))
    assert all(torch.equal(a["state_dict"][k], b["state_dict"][k]) for k in a["state_dict"])
    assert b["config"]["compile"] == "reduce-overhead" and b["config"]["fused_adam"] is True


def test_checkpoints_load_onto_the_asked_device_through_map_location(tmp_path, ds, monkeypatch):
    save_dataset(dataset_path(tmp_path, "wiping"), ds)
    train_stage.main(config(tmp_path, steps=1))
    seen = {}
    real_load = torch.load

    def spy(path, *args, **kw):
        seen.update(kw)
        return real_load(path, *args, **kw)
    monkeypatch.setattr(torch, "load", spy)
    ckpt, net = models.load_checkpoint(tmp_path / "checkpoints/wiping/act_proposed/model.pt",
                                       device="cpu")
    # a CUDA-trained checkpoint comes back onto the CPU (and the reverse) by map_location alone
    assert seen["map_location"] == "cpu" and seen["weights_only"] is True
    assert all(p.device.type == "cpu" for p in net.parameters())
    assert ckpt["mean"].device.type == "cpu"


def test_deterministic_flag_trains_the_same_on_the_cpu(tmp_path, ds):
    for run, kw in (("plain", {}), ("det", dict(deterministic=True))):
        save_dataset(dataset_path(tmp_path / run, "wiping"), ds)
        train_stage.main(config(tmp_path / run, steps=2, seed=2, **kw))
    torch.use_deterministic_algorithms(False)
    a, b = (torch.load(tmp_path / r / "checkpoints/wiping/act_proposed/model.pt",
                       weights_only=True)["state_dict"] for r in ("plain", "det"))
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_loss_weight_overrides_are_recorded_and_retrain(tmp_path, ds, capsys):
    save_dataset(dataset_path(tmp_path, "wiping"), ds)
    train_stage.main(config(tmp_path, steps=2))
    out = tmp_path / "checkpoints" / "wiping" / "act_proposed"
    assert torch.load(out / "weights.pt", weights_only=True)["loss_weights"] == list(
        paper.LOSS_WEIGHTS["wiping"]["act_proposed"])
    capsys.readouterr()
    train_stage.main(config(tmp_path, steps=2, beta=0.3, gamma=2.5))
    assert "loss weights, snapshots, EMA, its time constant or lr schedule), retraining" in capsys.readouterr().out
    assert torch.load(out / "weights.pt", weights_only=True)["loss_weights"] == [1.0, 0.3, 2.5]
    with pytest.raises(StageError, match="no weak-label loss"):
        train_stage.main(config(tmp_path, model="act", steps=2, gamma=1.0))
