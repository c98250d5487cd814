"""The closed loop's timing and wiring, with policies whose chunks say who made them: the policy
gets the measured state, A_t[1] is what the follower tracks for the next 20 control steps, a
rollout does not depend on the rest of its batch (also with the committed models), and z_cmd
reaches the decoder in order."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from common import paper
from common.learn import models
from common.evaluate import rollout
from common.sim.simulator import Simulator

W, D = paper.WINDOW, paper.STATE_DIM


class TaggedPolicy:
    """Chunk j of call t holds the measured state it was given, with q1 moved by 1e-4 * (100 t + j):
    the command then tells which call and which chunk entry it came from."""
    window = W

    def __init__(self):
        self.calls, self.seen = 0, []

    def tag(self, t, j):
        return 1e-4 * (100 * t + j)

    def predict(self, states, z):
        t, self.calls = self.calls, self.calls + 1
        self.seen.append(np.array(states, copy=True))
        chunk = np.repeat(np.asarray(states, float)[:, None, :], W, axis=1)
        chunk[:, :, 0] += self.tag(t, np.arange(W))[None, :]
        return chunk


def test_policy_gets_the_measured_state_and_a_t1_is_held_for_20_steps(monkeypatch):
    tracked = []
    original = Simulator.step_follow

    def spy(self, cmd):
        tracked.append(np.array(cmd, copy=True))
        return original(self, cmd)
    monkeypatch.setattr(Simulator, "step_follow", spy)
    policy = TaggedPolicy()
    spec = rollout.RolloutSpec("tag", "grid", 0, (0.0, 0.0, 0.0), "none", seed=3)
    (res,) = rollout.run_batch("wiping", policy, [spec], horizon_s=0.4)
    ep = res["episode"]
    n = len(ep["command"])
    assert n == policy.calls == 10
    for t in range(n):
        # the policy saw the state recorded at learning step t (the measured follower state;
        # the record keeps float32)
        np.testing.assert_allclose(policy.seen[t][0], ep["state"][t], atol=1e-6)
        # "none": the command is the newest chunk's entry 1, i.e. s_t's q1 + tag(t, 1), on the
        # command grid; the tags of neighbouring entries (j = 0, 2) or calls differ by 1e-4 or more
        block = np.asarray(tracked[t * paper.DOWNSAMPLE:(t + 1) * paper.DOWNSAMPLE])
        q = rollout.COMMAND_QUANTUM
        assert block[0, 0] == pytest.approx(policy.seen[t][0, 0] + policy.tag(t, 1),
                                            abs=q / 2 + 1e-12)
        np.testing.assert_allclose(block[0] / q, np.round(block[0] / q), rtol=0, atol=1e-6)
        # ... and the follower tracks that one command for the 20 control steps that follow
        assert len(block) == paper.DOWNSAMPLE and (block == block[0]).all()
        np.testing.assert_allclose(block[0], ep["command"][t], atol=1e-6)


def test_a_rollout_does_not_depend_on_the_rest_of_its_batch():
    class Const:
        window = W

        def predict(self, states, z):
            chunk = np.repeat(np.asarray(states, float)[:, None, :], W, axis=1)
            chunk[:, :, 1] -= 0.02 * np.asarray(z)[:, :1]
            return chunk
    a = rollout.RolloutSpec("a", "grid", 1, (1.0, 0.0, 0.0), "invlog", seed=5)
    b = rollout.RolloutSpec("b", "grid", 1, (-2.0, 0.0, 0.0), "inv", seed=6)
    alone = rollout.run_batch("pick_and_place", Const(), [a], horizon_s=1.0)[0]["episode"]
    batched = rollout.run_batch("pick_and_place", Const(), [b, a], horizon_s=1.0)[1]["episode"]
    for key in ("state", "command", "z_cmd", "object_pos"):
        np.testing.assert_array_equal(alone[key], batched[key])


@pytest.mark.parametrize("name", ["cvae_lstm_proposed", "act_proposed"])
def test_z_reaches_the_decoder_column_by_column(name, tmp_path):
    torch.manual_seed(0)
    net = models.build_model(name, **dict(models.default_model_args(name), dropout=0.0)
                             if name.startswith("act") else models.default_model_args(name))
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    A = torch.randn(8, W, D).cumsum(1) * 0.1
    y = torch.full((8, 2), 0.5)
    for _ in range(2):  # a model trained for 2 steps
        loss = models.compute_losses(net, A, y, (1.0, 0.3, 2.5))["total"]
        opt.zero_grad()
        loss.backward()
        opt.step()
    net.eval()
    s = A[:1, 0]

    def reaches(decode) -> torch.Tensor:
        """Which z columns the decoder's output depends on (gradient at z = 0, per column)."""
        z = torch.zeros(1, paper.LATENT_DIM, requires_grad=True)
        (g,) = torch.autograd.grad(decode(z, s).abs().sum(), z, allow_unused=True)
        return torch.zeros(paper.LATENT_DIM, dtype=torch.bool) if g is None else g[0].abs() > 0
    assert reaches(net.decode).all()  # every z column reaches the output
    for k in range(paper.LATENT_DIM):  # and column k of z_cmd is latent k
        zk = torch.zeros(1, paper.LATENT_DIM)
        zk[0, k] = 2.0
        changed = (net.decode(zk, s) - net.decode(torch.zeros_like(zk), s)).abs().max()
        assert changed > 1e-6
    # A decoder that ignored z fails the same check:
    assert not reaches(lambda z, s_t: net.decode(torch.zeros_like(z), s_t)).any()


def test_policy_passes_z_cmd_columns_in_order(tmp_path):
    class Spy:
        window = W
        zs = []

        def predict(self, states, z):
            self.zs.append(np.array(z, copy=True))
            return np.repeat(np.asarray(states, float)[:, None, :], W, axis=1)
    spy = Spy()
    specs = [rollout.RolloutSpec("z", "grid", 3, (0.0, 0.0, -2.0), "invlog", seed=1),
             rollout.RolloutSpec("y", "grid", 1, (1.0, 0.0, 0.0), "invlog", seed=1)]
    rollout.run_batch("wiping", spy, specs, horizon_s=0.2)
    assert (spy.zs[0] == np.array([[0.0, 0.0, -2.0], [1.0, 0.0, 0.0]])).all()


ROOT = Path(__file__).resolve().parent.parent.parent
COMMITTED = {m: ROOT / "results" / "cpu" / "checkpoints" / "pick_and_place" / m / "weights.pt"
             for m in ("act", "cvae_lstm_proposed")}


@pytest.mark.parametrize("name", sorted(COMMITTED))
def test_the_real_policies_are_batch_invariant(name):
    """A committed model's rows agree to 1e-12 in every batch (float64; models.MIN_BATCH), which
    the command grid absorbs, and a closed-loop rollout's commands and states are the same bits
    alone and inside a batch of other rollouts."""
    if not COMMITTED[name].exists():
        pytest.skip(f"{COMMITTED[name]} is not committed here")
    torch.set_num_threads(1)
    policy = models.load_policy(COMMITTED[name])
    rng = np.random.default_rng(3)
    S = (policy.mean.numpy() + policy.std.numpy() * rng.standard_normal((173, D))).astype(np.float32)
    Z = rng.standard_normal((173, 3)).astype(np.float32)
    ref = policy.predict(S, Z)
    for n in (1, 2, 3, 4, 5, 8, 50):
        for start in (0, 7):
            out = policy.predict(S[start:start + n], Z[start:start + n])
            np.testing.assert_allclose(out, ref[start:start + n], rtol=0, atol=1e-12,
                                       err_msg=f"batch of {n}")
            np.testing.assert_array_equal(rollout.quantize_command(out[:, 1]),
                                          rollout.quantize_command(ref[start:start + n, 1]))
    specs = rollout.starts_specs(rollout.START_SPLITS["dev"], n=4)
    alone = rollout.run_batch("pick_and_place", policy, specs[:1], horizon_s=0.8)[0]["episode"]
    batched = rollout.run_batch("pick_and_place", policy, specs[::-1], horizon_s=0.8)[-1]["episode"]
    for key in ("command", "state"):
        np.testing.assert_array_equal(np.asarray(alone[key]), np.asarray(batched[key]))
