"""The closed loop of 04_rollout without a trained model: a policy that predicts a recorded demo's
own future (so the loop, the ensembler and the checks are tested before any learning), a rollout
that is deterministic for a fixed seed, and an unstable one that becomes a recorded failure."""

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from common import paper
from common.io import load_script
from common.sim import scripted_operator as op, robot, tasks
from common.evaluate import rollout
from common.sim.scripted_operator import run_demo
from common.sim.simulator import Simulator


class DemoPolicy:
    """Predicts A_t as the demo's states t..t+W-1 (learning step t counted per call)."""
    window = paper.WINDOW

    def __init__(self, demo_state: np.ndarray):
        pad = np.repeat(demo_state[-1:], self.window, axis=0)
        self.future = np.concatenate([demo_state, pad])
        self.t = 0

    def predict(self, states, z):
        chunk = self.future[self.t:self.t + self.window]
        self.t += 1
        return np.repeat(chunk[None], len(states), axis=0)


class ConstantPolicy:
    """Predicts 'stay where you are' with a z-dependent offset: enough for determinism checks."""
    window = paper.WINDOW

    def predict(self, states, z):
        chunk = np.repeat(np.asarray(states, float)[:, None, :], self.window, axis=1)
        chunk[:, :, 1] += 0.05 * np.asarray(z)[:, :1]
        return chunk


class ExplodingPolicy:
    """A network that diverges at its fourth call: every chunk from then on is NaN."""
    window = paper.WINDOW

    def __init__(self):
        self.calls = 0

    def predict(self, states, z):
        self.calls += 1
        chunk = np.repeat(np.asarray(states, float)[:, None, :], self.window, axis=1)
        if self.calls > 3:
            chunk[:, :, 8:16] = np.nan
        return chunk


@pytest.fixture(scope="module")
def wiping_demo():
    sim = Simulator("wiping", with_leader=True)
    return run_demo(sim, (1.0, 1.0), np.random.default_rng([0, 0, 9]))


def test_replayed_demo_passes_through_the_rollout_loop(wiping_demo, monkeypatch):
    assert tasks.check("wiping", wiping_demo) == ""
    # Start the rollout where the demo started.
    q0 = wiping_demo["state"][0, :8].astype(float)
    obj = wiping_demo["object_pos"][0, :2].astype(float)
    monkeypatch.setattr(rollout, "initial_conditions", lambda task, seed: (q0, obj))
    spec = rollout.RolloutSpec("replay", "grid", 0, (0.0, 0.0, 0.0), "invlog", seed=1)
    (res,) = rollout.run_batch("wiping", DemoPolicy(wiping_demo["state"]), [spec],
                               horizon_s=float(wiping_demo["time_s"][-1]))
    assert res["failure_reason"] == ""
    assert abs(res["features"]["temporal"] - tasks.features("wiping", wiping_demo)["temporal"]) < 0.3


def test_rollout_is_deterministic_for_a_fixed_seed():
    specs = [rollout.RolloutSpec("a", "grid", 1, (1.0, 0.0, 0.0), "invlog", seed=3),
             rollout.RolloutSpec("b", "chunking", 0, (0.0, 0.0, 0.0), "exp", seed=4,
                                 schedule=((0.5, (0.0, 1.0, 0.0)),))]
    first = rollout.run_batch("pick_and_place", ConstantPolicy(), specs, horizon_s=1.2)
    second = rollout.run_batch("pick_and_place", ConstantPolicy(), specs, horizon_s=1.2)
    for r1, r2 in zip(first, second):
        for key in ("state", "command", "z_cmd", "object_pos"):
            assert np.array_equal(r1["episode"][key], r2["episode"][key])
    other = rollout.run_batch("pick_and_place", ConstantPolicy(),
                              [rollout.RolloutSpec("a", "grid", 1, (1.0, 0.0, 0.0), "invlog", seed=5)],
                              horizon_s=1.2)
    assert not np.array_equal(other[0]["episode"]["state"], first[0]["episode"]["state"])
    # The schedule switched z_cmd at 0.5 s.
    z = first[1]["episode"]["z_cmd"]
    assert z[0, 1] == 0.0 and z[-1, 1] == 1.0


def test_unstable_simulation_is_a_recorded_failure():
    specs = [rollout.RolloutSpec("boom", "grid", 0, (0.0, 0.0, 0.0), "none", seed=1)]
    (res,) = rollout.run_batch("wiping", ExplodingPolicy(), specs, horizon_s=2.0)
    assert res["failure_reason"] == "simulation unstable"
    assert res["episode"]["unstable"]


def test_grids_match_the_paper():
    proposed = rollout.grid_specs("act_proposed", 0, n_sets=1, zero_offset_set=False)
    baseline = rollout.grid_specs("cvae_lstm", 0, n_sets=1, zero_offset_set=False)
    assert len(proposed) == 9 and len(baseline) == 13
    assert {s.axis for s in proposed} == {0, 1, 2}
    assert all(sum(v != 0 for v in s.z) <= 1 for s in baseline)
    chunk = rollout.chunking_specs(0)
    # four schemes + exp at the sensitivity m, each trial switched and as its no-switch control
    assert len(chunk) == 5 * rollout.CHUNKING_TRIALS * 2
    assert all(s.schedule and s.switch_from_grasp for s in chunk)
    assert sorted({s.exp_m for s in chunk if s.weighting == "exp"}) == [paper.EXP_WEIGHT_M, 0.1]
    switched = {(s.weighting, s.exp_m, s.trial): s for s in chunk if s.kind == "chunking"}
    controls = [s for s in chunk if s.kind == "chunking_control"]
    assert len(controls) == len(switched)
    for c in controls:  # the same trial (start, schedule times), z held at its first value
        s = switched[(c.weighting, c.exp_m, c.trial)]
        assert c.hold_z and (c.seed, c.z, c.schedule) == (s.seed, s.z, s.schedule)
        assert np.array_equal(c.z_at(100.0, 0.0), np.asarray(c.z))
        assert not np.array_equal(s.z_at(rollout.SWITCH_T1_S + 0.1, 0.0), np.asarray(s.z))
    starts = rollout.starts_specs(0)
    assert len(starts) == rollout.N_STARTS and all(s.z == (0.0, 0.0, 0.0) for s in starts)
    grid_seeds = {s.seed for s in rollout.grid_specs("act", 0)}
    assert len({s.seed for s in starts}) == rollout.N_STARTS and not grid_seeds & {s.seed for s in starts}
    assert all(s.weighting == paper.DEFAULT_WEIGHTING for s in starts)  # every table's starts
    other = rollout.starts_specs(0, weighting="none")  # a diagnostic pilot's: the same starts otherwise
    assert all(s.weighting == "none" for s in other) and [s.seed for s in other] == [s.seed for s in starts]
    with pytest.raises(ValueError, match="weighting"):
        rollout.starts_specs(0, weighting="uniform")


def test_grid_settings_of_one_set_share_their_initial_conditions():
    # INIT_SETS matched sets of 13 settings, and set 0 again at zero object offset.
    specs = rollout.grid_specs("cvae_lstm", 100)
    assert len(specs) == 13 * (rollout.INIT_SETS + 1)
    starts = {}
    for s in specs:
        q0, obj = rollout.spec_start("wiping", s)
        starts.setdefault((s.init_set, s.zero_offset), set()).add((tuple(q0), tuple(obj)))
    assert all(len(v) == 1 for v in starts.values())  # one start per set: z is the only difference
    assert len({next(iter(v)) for v in starts.values()}) == rollout.INIT_SETS + 1  # sets differ
    assert {(s.z, s.init_set, s.zero_offset) for s in specs} == {(s.z, *k) for s in specs for k in starts}
    # The zero-offset set: set 0's start pose, the object at its nominal place.
    (q_set0, obj_set0), = starts[(0, False)]
    (q_zero, obj_zero), = starts[(0, True)]
    assert q_zero == q_set0 and obj_zero != obj_set0
    assert np.allclose(obj_zero, robot.BOARD_CENTER)
    assert np.abs(np.asarray(obj_set0) - robot.BOARD_CENTER).max() <= op.OBJECT_OFFSET_M


def test_chunking_switch_happens_after_the_grasp(wiping_demo, monkeypatch):
    q0 = wiping_demo["state"][0, :8].astype(float)
    obj = wiping_demo["object_pos"][0, :2].astype(float)
    monkeypatch.setattr(rollout, "initial_conditions", lambda task, seed: (q0, obj))
    spec, control = rollout.chunking_specs(0)[:2]  # slow -> fast, SWITCH_T1_S after the grasp
    assert control.hold_z and control.trial == spec.trial
    res, res_control = rollout.run_batch("wiping", DemoPolicy(wiping_demo["state"]), [spec, control],
                                         horizon_s=float(wiping_demo["time_s"][-1]))
    ep, t_grasp = res["episode"], res["grasp_t"]
    held = np.asarray(ep["held"], bool)
    assert t_grasp == ep["time_s"][np.argmax(held)]  # the first sample that holds the eraser
    (t_switch,) = res["switch_times"]
    assert t_switch == pytest.approx(t_grasp + rollout.SWITCH_T1_S) and t_switch > t_grasp
    z2 = ep["z_cmd"][:, 1]
    t = ep["time_s"][:len(z2)]
    assert np.all(z2[t < t_switch] == spec.z[1]) and np.all(z2[t >= t_switch] == 1.0)
    # z*_after as 04_rollout.py records it: what was commanded, the held z in the control
    after = t_switch + paper.LEARNING_PERIOD_S
    assert list(rollout.z_commanded_at(ep, after)) == [0.0, 1.0, 0.0]
    assert list(rollout.z_commanded_at(res_control["episode"], after)) == list(spec.z)
    assert np.isnan(rollout.z_commanded_at(ep, ep["time_s"][-1] + 1.0)).all()


def test_command_jump_reads_the_largest_step_after_the_switch():
    t = np.arange(50) * paper.LEARNING_PERIOD_S
    cmd = np.zeros((50, paper.STATE_DIM))
    cmd[30:, 3] = 0.2  # a 0.2 rad step of joint 4 at t = 1.2 s
    cmd[10:, 8] = 5.0  # a velocity channel: not an angle, ignored
    after, before = rollout.command_jump({"time_s": t, "command": cmd}, t_switch=1.0)
    assert after == pytest.approx(0.2) and before == 0.0


def _rollout_stage():
    return load_script(Path(__file__).resolve().parents[2] / "04_rollout.py", "rollout_stage")


def test_rollouts_count_as_done_only_with_traces_and_the_same_checkpoint(tmp_path):
    stage = _rollout_stage()
    final, ckpt = tmp_path / "rollouts", tmp_path / "model.pt"
    ckpt.write_bytes(b"weights v1")
    assert stage.not_done_reason(final, ckpt) == "not run"
    final.mkdir()
    pd.DataFrame({"trace": ["traces/a.npz"]}).to_csv(final / "rollouts.csv", index=False)
    assert stage.not_done_reason(final, ckpt) == "records without their traces"  # a fresh clone
    (final / "traces").mkdir()
    (final / "traces" / "a.npz").write_bytes(b"")
    assert stage.not_done_reason(final, ckpt) == ""  # no fingerprint recorded: complete
    info = {"checkpoint_sha256": stage.file_sha256(ckpt), "eval_numerics": rollout.eval_numerics()}
    (final / "info.json").write_text(json.dumps(info))
    assert stage.not_done_reason(final, ckpt) == ""
    # made under other evaluation numerics, or before they were recorded (float32): redone
    for other in ({**info, "eval_numerics": "float32 decoder, command grid 1e-05"},
                  {"checkpoint_sha256": info["checkpoint_sha256"]}):
        (final / "info.json").write_text(json.dumps(other))
        assert stage.not_done_reason(final, ckpt).startswith("evaluated under other numerics")
    assert rollout.LEGACY_NUMERICS in stage.not_done_reason(final, ckpt)
    (final / "info.json").write_text(json.dumps(info))
    ckpt.write_bytes(b"weights v2")  # retrained since
    assert stage.not_done_reason(final, ckpt) == "the checkpoint changed since"


def test_eval_numerics_names_the_decoder_dtype_and_the_grid(monkeypatch):
    import torch
    from common.learn import models
    assert rollout.eval_numerics() == "float64 decoder, command grid 1e-05"
    monkeypatch.setattr(models, "EVAL_DTYPE", torch.float32)
    assert rollout.eval_numerics().startswith("float32 decoder")


def test_grasp_attempts_record_the_hand_object_offset(wiping_demo):
    attempts = tasks.grasp_attempts(wiping_demo)
    assert len(attempts) == 1 and attempts[0]["taken"]  # the demo closes once, on the eraser
    a = attempts[0]
    assert a["q8"] < robot.GRASP_ATTEMPT_BELOW and abs(a["jaw_mm"]) < 10 and abs(a["across_mm"]) < 10
    held = np.asarray(wiping_demo["held"], bool)
    # Recorded as the fingers start to close, before the jaws reach the eraser and take it.
    assert a["t_s"] <= wiping_demo["time_s"][np.argmax(held)] <= a["t_s"] + 1.0
    # A hand that closes 3 cm beside the object: an attempt, offset recorded, nothing taken.
    ep = dict(wiping_demo)
    ep["held"] = np.zeros_like(held)
    ep["grasp_gap"] = wiping_demo["grasp_gap"] + np.array([0.03, 0.0, 0.0], np.float32)
    (miss,) = tasks.grasp_attempts(ep)
    assert not miss["taken"] and miss["jaw_mm"] == pytest.approx(a["jaw_mm"] + 30, abs=1e-3)


def test_a_chunking_trial_runs_until_its_three_cycles_are_done(monkeypatch):
    # A slow demo (three cycles take ~12.4 s) replayed as a chunking trial: the switch window
    # alone (SWITCH_T1_S + SWITCH_WINDOW_S = 13 s after the grasp) would end it too early.
    sim = Simulator("wiping", with_leader=True)
    slow = run_demo(sim, (0.5, 0.0), np.random.default_rng([0, 0, 11]))
    assert tasks.check("wiping", slow) == ""
    q0, obj = slow["state"][0, :8].astype(float), slow["object_pos"][0, :2].astype(float)
    monkeypatch.setattr(rollout, "initial_conditions", lambda task, seed: (q0, obj))
    spec = rollout.chunking_specs(0)[3]  # a z1 switch: the replayed motion ignores z anyway
    (res,) = rollout.run_batch("wiping", DemoPolicy(slow["state"]), [spec])
    assert res["failure_reason"] == ""
    end = tasks.three_cycles_end(res["episode"])
    assert res["duration_s"] >= end > res["grasp_t"] + rollout.SWITCH_T1_S + rollout.SWITCH_WINDOW_S


def test_a_rollout_video_shows_every_other_sample_with_z_cmd(wiping_demo, tmp_path):
    import imageio_ffmpeg

    from common.sim.render import VIDEO_EVERY, VIDEO_SIZE, write_video
    n = 11
    ep = {k: np.asarray(wiping_demo[k])[:n] for k in ("time_s", "state", "object_pos")}
    ep["z_cmd"] = np.tile([0.0, 1.0, 0.0], (n, 1))
    path = write_video("wiping", ep, tmp_path / "v.mp4", "test")
    frames = imageio_ffmpeg.read_frames(str(path))
    meta = next(frames)
    assert meta["size"] == (VIDEO_SIZE[1], VIDEO_SIZE[0])
    assert meta["fps"] == pytest.approx(1 / (paper.LEARNING_PERIOD_S * VIDEO_EVERY))
    assert sum(1 for _ in frames) == len(range(0, n, VIDEO_EVERY))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["v.mp4"]  # no partial file left


def test_finger_latch_commands_open_or_closed_with_hysteresis():
    """The latch (04_rollout.py --finger latch): a sagging open finger stays open, a command past
    two thirds of the way closes it, and it opens again only past two thirds the other way."""
    latch = rollout.FingerLatch(1)
    seen = []
    for q8 in (1.0, 0.85, 0.5, 0.36, 0.2, 0.6, 0.69, 0.9):
        cmd = np.zeros((1, paper.STATE_DIM))
        cmd[0, 7], cmd[0, 15] = q8, 0.3
        latch.apply(cmd)
        seen.append(cmd[0, 7])
        assert cmd[0, 15] == 0.0
    o, c = robot.GRIPPER_OPEN, robot.GRIPPER_CLOSED
    assert seen == [o, o, o, c, c, c, o, o]


def test_finger_latch_leaves_finished_rollouts_alone():
    latch = rollout.FingerLatch(2)
    cmd = np.zeros((2, paper.STATE_DIM))
    cmd[:, 7] = 0.1
    latch.apply(cmd, active=np.array([True, False]))
    assert latch.closed.tolist() == [True, False]


def test_latched_rollout_of_a_demo_still_passes(monkeypatch):
    """The demo replayed through the loop with the latch: the finger is commanded open or closed
    only, and the task still succeeds (pick-and-place, the latch's case)."""
    sim = Simulator("pick_and_place", with_leader=True)
    demo = run_demo(sim, (0.5, 0.5), np.random.default_rng([0, 0, 4]))
    q0, obj = demo["state"][0, :8].astype(float), demo["object_pos"][0, :2].astype(float)
    spec = rollout.RolloutSpec("replay", "starts", 0, (0.0, 0.0, 0.0), "invlog", 0)
    res = rollout.run_batch("pick_and_place", DemoPolicy(demo["state"]), [spec], horizon_s=demo["time_s"][-1],
                            starts=[(q0, obj)], finger="latch")[0]
    q8 = res["episode"]["command"][:, 7].astype(float)
    is_open, is_closed = np.isclose(q8, robot.GRIPPER_OPEN), np.isclose(q8, robot.GRIPPER_CLOSED)
    assert (is_open | is_closed).all() and is_open.any() and is_closed.any()
    assert res["failure_reason"] == ""
    with pytest.raises(ValueError):
        rollout.run_batch("pick_and_place", DemoPolicy(demo["state"]), [spec], horizon_s=0.1, finger="snap")


def test_pilot_rollouts_are_the_starts_only():
    """04_rollout.py --sets 0 --no-zero-offset --no-chunking (the demos study's pilots): the 50
    independent starts and nothing else, for a proposed wiping model too."""
    stage = load_script(Path(__file__).resolve().parents[2] / "04_rollout.py", "rollout_stage")
    cfg = stage.Config(sets=0, no_zero_offset=True, no_chunking=True, run_dir=Path("x"))
    specs = stage.specs_for(cfg, "wiping", "cvae_lstm_proposed")
    assert len(specs) == rollout.N_STARTS and {s.kind for s in specs} == {"starts"}
    full = stage.specs_for(stage.Config(run_dir=Path("x")), "wiping", "cvae_lstm_proposed")
    assert {s.kind for s in full} == {"grid", "starts", "chunking", "chunking_control"}


def test_development_and_evaluation_starts_are_disjoint_from_each_other_and_the_rest():
    """Pilots choose on the development starts; the committed tables read the evaluation starts
    (paper.CHOICES "start_splits"): no seed, and so no start, is shared."""
    dev = {s.seed for s in rollout.starts_specs(rollout.START_SPLITS["dev"])}
    ev = {s.seed for s in rollout.starts_specs(rollout.START_SPLITS["eval"])}
    assert len(dev) == len(ev) == rollout.N_STARTS and not dev & ev
    others = {s.seed for s in rollout.grid_specs("act_proposed", rollout.EVAL_SEED0)}
    others |= {s.seed for s in rollout.chunking_specs(rollout.EVAL_SEED0)}
    assert not (dev | ev) & others
    # the seeds draw different starts (not only different numbers for the same draws)
    starts = {rollout.initial_conditions("pick_and_place", s)[1].tobytes() for s in dev | ev}
    assert len(starts) == 2 * rollout.N_STARTS
    # what 04_rollout evaluates on, and what the pilots evaluate on
    root = Path(__file__).resolve().parents[2]
    assert _rollout_stage().Config().seed == rollout.START_SPLITS["eval"]
    import inspect
    from common.evaluate import results
    roller = inspect.getsource(results.roll_dev_starts)  # the one roller of the development starts
    assert 'START_SPLITS["dev"]' in roller and "EVAL" not in roller
    for script in ("weights_arms.py", "dev_starts.py"):  # the pilots' and the seeds' dev records use it
        text = (root / "scripts" / script).read_text()
        assert "results.roll_dev_starts(" in text and "EVAL" not in text and "run_batch" not in text, script
    # the demos study over seeds rolls out the development starts (04_rollout --seed DEV_SEED0)
    from common import sweep
    _, jobs = sweep.load_experiment("demos_seeds")
    for job in jobs:
        cmd = next(c for c in job.commands if c[0] == "04_rollout.py")
        assert int(cmd[cmd.index("--seed") + 1]) == rollout.START_SPLITS["dev"], job.name
