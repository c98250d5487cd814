"""scripts/demos_seeds.py: the demos study pooled over training seeds, on a synthetic tree of job
records: per-seed successes, the pooled TSR with its interval over seeds, and paired contrasts;
scripts/leader_target.py's finger-closing time on synthetic commands."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
from common import paper  # noqa: E402
from common.evaluate import metrics  # noqa: E402
from common.evaluate.rollout import START_SPLITS, starts_specs  # noqa: E402
from common.io import StageError, load_script  # noqa: E402


def _script():
    return load_script(ROOT / "scripts" / "demos_seeds.py", "demos_seeds")


def _job(run_dir: Path, case: str, model: str, seed: int, successes: int, seed0: int | None = None,
         task: str = "pick_and_place"):
    seeds = [s.seed for s in starts_specs(START_SPLITS["dev"] if seed0 is None else seed0)]
    d = run_dir / case / f"{task}_{model}_seed{seed}" / "rollouts" / task / model
    d.mkdir(parents=True)
    ok = [i < successes for i in range(len(seeds))]
    pd.DataFrame(dict(kind="starts", z1=0.0, z2=0.0, z3=0.0, weighting="invlog", seed=seeds, success=ok,
                      **{f"feature_{d}": 1.0 for d in paper.DIRECTIVES[task]},
                      failure_reason=["" if s else "block missed" for s in ok])).to_csv(
        d / "rollouts.csv", index=False)


def test_pooled_over_seeds_and_paired_contrasts(tmp_path):
    mod = _script()
    run = tmp_path / "run"
    for seed, (person, base) in enumerate([(40, 30), (45, 32), (38, 31)]):
        _job(run, "person", "act", seed, person)
        _job(run, "base", "act", seed, base)
    _job(run, "person", "cvae_lstm", 0, 10)  # one seed only: no interval, marked
    _job(run, "base", "cvae_lstm", 0, 12)
    mod.main(["--run-dir", str(run), "--tables", str(tmp_path / "t")])
    pool = pd.read_csv(tmp_path / "t" / "demos_seeds.csv")
    act = pool[(pool["case"] == "person") & (pool["model"] == "act")]
    assert list(act["successes"]) == [40, 45, 38]
    tsr = [80.0, 90.0, 76.0]
    assert act["tsr"].iloc[0] == pytest.approx(sum(tsr) / 3)
    assert (act["lo"].iloc[0], act["hi"].iloc[0]) == pytest.approx(metrics.seed_interval(tsr))
    con = pd.read_csv(tmp_path / "t" / "demos_seeds_contrasts.csv").set_index("contrast")
    row = con.loc["person - base, ACT"]
    assert row["diff_pts"] == pytest.approx((20 + 26 + 14) / 3) and row["verdict"] == "holds"
    assert con.loc["person - base, CVAE-LSTM", "verdict"] == "too few seeds"
    assert "(1 of 3 seeds)" in (tmp_path / "t" / "demos_seeds.md").read_text()


def test_records_of_other_starts_or_none_are_refused(tmp_path):
    mod = _script()
    with pytest.raises(StageError, match="no finished job"):
        mod.main(["--run-dir", str(tmp_path / "empty"), "--tables", str(tmp_path / "t")])
    _job(tmp_path / "run", "base", "act", 0, 10, seed0=START_SPLITS["eval"])
    with pytest.raises(StageError, match="not the development starts"):
        mod.main(["--run-dir", str(tmp_path / "run"), "--tables", str(tmp_path / "t")])


def test_leader_target_finger_closing_time_tells_a_step_from_a_ramp():
    mod = load_script(ROOT / "scripts" / "leader_target.py", "leader_target")
    t = np.arange(-1.0, 1.0 + 1e-9, 0.04)
    step = np.where(t < 0.0, 1.0, 0.1)  # closes within one 40 ms sample
    ramp = np.clip(1.0 - 0.9 * (t + 0.5), 0.1, 1.0)  # falls 1.0 -> 0.1 over t in [-0.5, 0.5]
    assert mod.close_ms(t, step) == pytest.approx(0.0, abs=1e-6)  # both crossings at the same sample
    assert mod.close_ms(t, ramp) == pytest.approx(800.0, abs=40.0)  # 10% to 90% of a 1 s ramp
    assert np.isnan(mod.close_ms(t, np.full_like(t, 0.5)))  # never closes
    h = np.arange(50) * 0.04  # a raw chunk's horizon
    ms, moment = mod.fall(h, np.where(h < 0.4, 1.0, 0.1))  # a chunk that closes at 0.4 s
    assert ms == pytest.approx(0.0, abs=1e-6) and moment == pytest.approx(0.4)
    assert all(np.isnan(mod.fall(h, np.full(50, 1.0))))  # a chunk that predicts no closing


def test_lever_test_needs_the_gain_and_no_wider_spread():
    t = metrics.lever_test({"act": [40, 35, 30], "cvae_lstm": [10, 5, 0]},
                           {"act": [45, 40, 35], "cvae_lstm": [15, 10, 5]})
    assert t.adopt and (t.pooled_base, t.pooled_cand) == (120, 150)
    assert t.ranges == {"act": (10, 10), "cvae_lstm": (10, 10)}
    # +9 is one short of the gain
    assert not metrics.lever_test({"m": [10, 10]}, {"m": [15, 14]}).gain_ok
    # the gain, but one model's range grows by 6 > 5
    t = metrics.lever_test({"a": [20, 20], "b": [20, 20]}, {"a": [26, 20], "b": [30, 30]})
    assert t.gain_ok and not t.range_ok and not t.adopt and t.ranges["a"] == (0, 6)
    with pytest.raises(ValueError, match="models differ"):
        metrics.lever_test({"a": [1]}, {"b": [1]})
    # with `within`, a range that grows by more than 5 still passes when it is within 10 ...
    t = metrics.lever_test({"act_proposed": [15, 15, 20]}, {"act_proposed": [40, 33, 43]}, gain=5, within=10)
    assert t.ranges["act_proposed"] == (5, 10) and t.range_ok and t.adopt
    assert "or be 10 at most" in t.why(150)
    # ... and fails when it is not (the dropout rule's second step: 5 -> 17)
    t = metrics.lever_test({"a": [15, 15, 20]}, {"a": [40, 33, 50]}, gain=5, within=10)
    assert t.gain_ok and not t.range_ok
    assert not metrics.lever_test({"a": [15, 15, 20]}, {"a": [40, 33, 50]}, gain=5).range_ok


def test_demos_rule_waits_for_its_trainings_then_applies_the_lever_test(tmp_path):
    mod = _script()
    run = tmp_path / "run"
    for seed, (n4, n8) in enumerate([(40, 44), (30, 40), (35, 41)]):
        _job(run, "person", "act", seed, n4)
        _job(run, "person_demos8", "act", seed, n8)
        _job(run, "person", "cvae_lstm", seed, 10)
    mod.main(["--run-dir", str(run), "--tables", str(tmp_path / "t")])
    md = (tmp_path / "t" / "demos_seeds.md").read_text()
    assert "N8: not applied yet** (trainings rolled out: N4 6/6, N8 3/6)" in md
    assert "N8E: not applied yet** (trainings rolled out: N4 6/6, N8E 0/6)" in md
    for seed in range(3):  # CVAE-LSTM's N8 seeds: +20 in all, but its range grows 0 -> 10
        _job(run, "person_demos8", "cvae_lstm", seed, [5, 15, 10][seed] + 10)
    mod.main(["--run-dir", str(run), "--tables", str(tmp_path / "t")])
    md = (tmp_path / "t" / "demos_seeds.md").read_text()
    assert "N4 (4 demos per combination, 3200 steps: the committed data) stays against N8 (" in md
    assert "(a) met: 185 against 135" in md and "(b) not met" in md and "CVAE-LSTM 0 -> 10" in md
    con = pd.read_csv(tmp_path / "t" / "demos_seeds_contrasts.csv").set_index("contrast")
    assert con.loc["person_demos8 - person, ACT", "diff_pts"] == pytest.approx((8 + 20 + 12) / 3)


def test_batch_rule_reads_act_alone_with_half_the_gain(tmp_path):
    mod = _script()
    run = tmp_path / "run"
    for seed, (b1, p256) in enumerate([(40, 42), (30, 31), (35, 37)]):  # +5 of 150, ranges 10 -> 11
        _job(run, "person", "act", seed, b1)
        _job(run, "person_batch256", "act", seed, p256)
    mod.main(["--run-dir", str(run), "--tables", str(tmp_path / "t")])
    md = (tmp_path / "t" / "demos_seeds.md").read_text()
    assert ('**Rule (paper.CHOICES "step_budget"), P256: P256 (batch 256, 3200 steps) passes.** ACT on '
            "pick-and-place") in md
    assert "(a) met: 110 against 105 successes of 150 (needs +5)" in md and "ACT 10 -> 11" in md
    assert "N8: not applied yet** (trainings rolled out: N4 3/6, N8 0/6)" in md  # CVAE-LSTM missing


def test_dropout_confirmation_reads_its_own_experiment_and_its_looser_range_clause(tmp_path):
    """experiments/dropout_confirm.toml's jobs (ACT (Proposed), seeds 3-5, cases b1 and dropout01)
    are read apart from the demos study's, and the confirmation's (b) passes a range within 10."""
    mod = _script()
    run = tmp_path / "confirm"
    assert "not applied yet" in mod.confirm_rule(mod.job_successes(run, mod.CONFIRM_EXPERIMENT))
    for seed, (b1, d01) in zip((3, 4, 5), [(15, 40), (15, 33), (20, 43)]):
        _job(run, "b1", "act_proposed", seed, b1)
        _job(run, "dropout01", "act_proposed", seed, d01)
    jobs = mod.job_successes(run, mod.CONFIRM_EXPERIMENT)
    assert len(jobs) == 6 and set(jobs["seed"]) == {3, 4, 5}
    line = mod.confirm_rule(jobs)
    assert "D01 (dropout 0.1) passes" in line and "B1 15 / 15 / 20, D01 40 / 33 / 43" in line
    # a range of 17 fails (b) however large the gain
    for seed, (b1, d01) in zip((3, 4, 5), [(15, 40), (15, 33), (20, 50)]):
        _job(tmp_path / "wide", "b1", "act_proposed", seed, b1)
        _job(tmp_path / "wide", "dropout01", "act_proposed", seed, d01)
    line = mod.confirm_rule(mod.job_successes(tmp_path / "wide", mod.CONFIRM_EXPERIMENT))
    assert "B1 (no dropout, the committed cpu setting) stays" in line and "(b) not met" in line
    # ACT's jobs there are outside the rule: a descriptive line once both cases have every seed
    assert mod.confirm_outside(jobs) == ()
    for seed, (b1, d01) in zip((3, 4, 5), [(8, 45), (46, 44), (32, 40)]):
        _job(run, "b1", "act", seed, b1)
        if seed < 5:
            _job(run, "dropout01", "act", seed, d01)
    jobs = mod.job_successes(run, mod.CONFIRM_EXPERIMENT)
    assert mod.confirm_outside(jobs) == () and "D01 (dropout 0.1) passes" in mod.confirm_rule(jobs)
    _job(run, "dropout01", "act", 5, 40)
    (line,) = mod.confirm_outside(mod.job_successes(run, mod.CONFIRM_EXPERIMENT))
    assert "ACT at seeds 3, 4, 5, B1 8 / 46 / 32 (range 38), D01 45 / 44 / 40 (range 5)" in line


def test_noise_reading_needs_a_narrow_range_at_no_lower_tsr_than_b1(tmp_path):
    """experiments/noise_confirm.toml's cases are read against dropout_confirm's B1 ACT at seeds
    3-5: the reading holds only for a range within 10 successes AND pooled successes at least B1's
    less 10; a narrowing at a lower TSR (a floor) does not count; missing trainings are named."""
    mod = _script()
    confirm, noise = tmp_path / "confirm", tmp_path / "noise"
    for seed, b1 in zip((3, 4, 5), (46, 20, 35)):  # 101 of 150
        _job(confirm, "b1", "act", seed, b1)
    for seed, (b256, lr) in zip((3, 4, 5), [(36, 15), (30, 12), (40, 20)]):
        _job(noise, "batch256", "act", seed, b256)
        if seed < 5:
            _job(noise, "lr1e4", "act", seed, lr)
    lines = mod.noise_reading(mod.job_successes(noise, mod.NOISE_EXPERIMENT),
                              mod.job_successes(confirm, mod.CONFIRM_EXPERIMENT))
    assert len(lines) == 2
    assert "the reading holds.**" in lines[0] and "36 / 30 / 40 (range 10: within 10)" in lines[0]
    assert "106 of 150 successes against B1's 101" in lines[0] and "at least 91 needed: met" in lines[0]
    assert "not read yet** (trainings rolled out: B1 3/3, lr1e4 2/3)" in lines[1]
    _job(noise, "lr1e4", "act", 5, 20)  # 15 / 12 / 20: narrow, but 47 of 150 is a floor
    lines = mod.noise_reading(mod.job_successes(noise, mod.NOISE_EXPERIMENT),
                              mod.job_successes(confirm, mod.CONFIRM_EXPERIMENT))
    assert "the reading does not hold.**" in lines[1] and "(range 8: within 10)" in lines[1]
    assert "at least 91 needed: not met" in lines[1] and len(lines) == 2
    for seed, b1 in zip((3, 4, 5), (40, 44, 30)):  # the same-machine B1: one more line, no reading
        _job(noise, "b1_here", "act", seed, b1)
    lines = mod.noise_reading(mod.job_successes(noise, mod.NOISE_EXPERIMENT),
                              mod.job_successes(confirm, mod.CONFIRM_EXPERIMENT))
    assert len(lines) == 3 and "succeeds 40 / 44 / 30 times (range 14), 114 of 150" in lines[2]
    assert "the reading does not hold.**" in lines[1]
    for seed, v in zip((3, 4, 5), (8, 7, 4)):  # the case extended to CVAE-LSTM: a line once every seed is in
        _job(noise, "b1_here", "cvae_lstm", seed, v)
        lines = mod.noise_reading(mod.job_successes(noise, mod.NOISE_EXPERIMENT),
                                  mod.job_successes(confirm, mod.CONFIRM_EXPERIMENT))
        assert len(lines) == (4 if seed == 5 else 3)
    assert "CVAE-LSTM in the same case" in lines[3] and "8 / 7 / 4 (range 4), 19 of 150" in lines[3]
    for seed, v in zip((3, 4, 5), (45, 47, 40)):  # the case on wiping: a line of its own, once its seeds are in
        _job(noise, "b1_here", "act", seed, v, task="wiping")
        lines = mod.noise_reading(mod.job_successes(noise, mod.NOISE_EXPERIMENT),
                                  mod.job_successes(confirm, mod.CONFIRM_EXPERIMENT))
        assert len(lines) == (5 if seed == 5 else 4)
        assert "succeeds 40 / 44 / 30 times (range 14), 114 of 150" in lines[2]  # pick-and-place's alone
    assert "The same case on wiping" in lines[4] and "ACT 45 / 47 / 40 (range 7)" in lines[4]
    for seed in (3, 4, 5):
        shutil.rmtree(noise / "b1_here" / f"pick_and_place_cvae_lstm_seed{seed}")
        shutil.rmtree(noise / "b1_here" / f"wiping_act_seed{seed}")
    (noise / "batch256" / "pick_and_place_act_seed5" / "rollouts" / "pick_and_place" / "act"
     / "rollouts.csv").unlink()
    _job(noise, "wide", "act", 5, 0)  # not a declared case: not a job of the experiment, ignored
    jobs = mod.job_successes(noise, mod.NOISE_EXPERIMENT)
    assert set(jobs["case"]) == {"batch256", "lr1e4", "b1_here"} and len(jobs) == 8
    with pytest.raises(StageError, match="log.jsonl"):
        mod.job_successes(noise, mod.NOISE_EXPERIMENT, val_rec=True)  # a job without its training log
    for d in (noise / "batch256").iterdir():
        log = d / "checkpoints" / "pick_and_place" / "act" / "log.jsonl"
        log.parent.mkdir(parents=True)
        log.write_text('{"step": 3200, "split": "val", "rec": 0.25}\n{"step": 3200, "split": "train", "rec": 0.5}\n')
    for case in ("lr1e4", "b1_here"):
        for d in (noise / case).iterdir():
            log = d / "checkpoints" / "pick_and_place" / "act" / "log.jsonl"
            log.parent.mkdir(parents=True)
            log.write_text('{"step": 3200, "split": "val", "rec": 0.5}\n')
    jobs = mod.job_successes(noise, mod.NOISE_EXPERIMENT, val_rec=True)
    assert list(jobs.sort_values(["case", "seed"])["val_rec"]) == [0.5] * 3 + [0.25] * 2 + [0.5] * 3


def _log(job_dir: Path, model: str, rec: float) -> None:
    log = job_dir / "checkpoints" / "pick_and_place" / model / "log.jsonl"
    log.parent.mkdir(parents=True)
    log.write_text(f'{{"step": 3200, "split": "val", "rec": {rec}}}\n')


def test_protocol_reading_needs_nearly_every_3_seeds_within_20_points_at_no_lower_tsr(tmp_path):
    """experiments/paper_protocol.toml's six trainings are read against the committed setting's
    six (the demos study's person ACT at seeds 0-2 with dropout_confirm's b1 at 3-5): it holds only
    when the share of 3 within 20 points is at least 0.9 AND the pooled TSR is at least the
    committed six's less 10 points; it waits for all six."""
    mod = _script()
    demos, confirm = tmp_path / "demos", tmp_path / "confirm"
    for seed, v in zip((0, 1, 2), (42, 40, 31)):
        _job(demos, "person", "act", seed, v)
        _job(demos, "person", "cvae_lstm", seed, 0)  # another model: not the reference
    for seed, v in zip((3, 4, 5), (46, 20, 35)):  # the committed six: 214 of 300, 71.3%
        _job(confirm, "b1", "act", seed, v)
    committed = mod.six_committed(mod.job_successes(demos), mod.job_successes(confirm, mod.CONFIRM_EXPERIMENT))
    assert sorted(committed["successes"]) == [20, 31, 35, 40, 42, 46]

    def read(name, counts):
        protocol = tmp_path / name
        for seed, v in enumerate(counts):
            _job(protocol, "paper", "act", seed, v)
            _log(protocol / "paper" / f"pick_and_place_act_seed{seed}", "act", 0.5 + seed / 1000)
        _job(protocol, "wide", "act", 0, 0)  # not a declared case: ignored
        return mod.protocol_reading(mod.job_successes(protocol, mod.PROTOCOL_EXPERIMENT, val_rec=True), committed)

    assert "not read yet** (trainings rolled out: the paper's protocol 5/6, the committed setting 6/6)" in read(
        "five", (36, 38, 30, 33, 40))
    line = read("narrow", (36, 38, 30, 33, 40, 35))  # within 10 successes: every 3 within 20 points
    assert "the reading holds.**" in line and "36 / 38 / 30 / 33 / 40 / 35 (range 20 points" in line
    assert "share of every 3 within 20 points 1.00, at least 0.9 needed: met" in line
    assert "pooled TSR 70.7% against the committed setting's six, 71.3%" in line
    assert "at least 61.3% needed: met" in line and "0.500 / 0.501 / 0.502 / 0.503 / 0.504 / 0.505" in line
    share = metrics.chance_within([72, 76, 60, 66, 80, 40], 20.0)  # one seed at 40%
    line = read("one_low", (36, 38, 30, 33, 40, 20))
    assert share < 0.9 and f"share of every 3 within 20 points {share:.2f}, at least 0.9 needed: not met" in line
    assert "the reading does not hold.**" in line
    line = read("floor", (10, 11, 12, 10, 11, 12))  # together, but at the floor: 20-24%
    assert "at least 0.9 needed: met" in line and "at least 61.3% needed: not met" in line
    assert "the reading does not hold.**" in line


def test_proposed_protocol_reading_needs_three_seeds_within_20_points_at_no_lower_tsr(tmp_path):
    """experiments/paper_protocol_proposed.toml's three trainings of ACT (Proposed) are read against
    the demos study's person ACT (Proposed) at seeds 0-2: it holds only when their range is at most
    20 points AND the pooled TSR is at least the committed setting's less 10 points."""
    mod = _script()
    demos = tmp_path / "demos"
    for seed, v in zip((0, 1, 2), (15, 15, 20)):  # the committed setting: 50 of 150, 33.3%
        _job(demos, "person", "act_proposed", seed, v)
        _job(demos, "person", "act", seed, 40)  # another model: not the reference
    per_job = mod.job_successes(demos)

    def read(name, counts):
        run = tmp_path / name
        for seed, v in enumerate(counts):
            _job(run, "paper", "act_proposed", seed, v)
            _log(run / "paper" / f"pick_and_place_act_proposed_seed{seed}", "act_proposed", 0.4 + seed / 1000)
        return mod.proposed_protocol_reading(mod.job_successes(run, mod.PROPOSED_EXPERIMENT, val_rec=True), per_job)

    assert "not read yet** (trainings rolled out: the paper's protocol 2/3, the committed setting 3/3)" in read(
        "two", (30, 31))
    line = read("narrow", (30, 40, 35))
    assert "the reading holds.**" in line and "30 / 40 / 35 (range 20 points, at most 20 needed: met)" in line
    assert "pooled TSR 70.0% against the committed setting's 33.3% (15 / 15 / 20; at least 23.3% needed: met)" in line
    assert "0.400 / 0.401 / 0.402" in line
    assert "the reading does not hold.**" in read("wide", (30, 45, 35))  # 30 points apart
    line = read("low", (10, 11, 11))  # together, but below the committed setting less 10
    assert "at least 23.3% needed: not met" in line and "the reading does not hold.**" in line


@pytest.mark.parametrize("case", ["person_batch256", "person_hidden256"])
def test_lstm_reading_needs_five_more_successes_and_seeds_within_20_points(tmp_path, case):
    """A paper-size case's CVAE-LSTM against the person case's at seeds 0-2: it holds only when the
    pooled successes gain at least metrics.LEVER_GAIN // 2 AND the three seeds lie within 20
    points; ACT's trainings of the case are not its reference."""
    mod = _script()

    def read(name, counts):
        run = tmp_path / name
        for seed, v in enumerate((14, 12, 4)):  # the person case: 30 of 150
            _job(run, "person", "cvae_lstm", seed, v)
            _job(run, case, "act", seed, 45)
        for seed, v in enumerate(counts):
            _job(run, case, "cvae_lstm", seed, v)
        return mod.lstm_reading(mod.job_successes(run), case)

    assert f"not read yet** (trainings rolled out: {case} 2/3, the person case 3/3)" in read("two", (20, 20))
    line = read("holds", (15, 10, 10))
    assert "the reading holds.**" in line and "15 / 10 / 10 (range 10 points, at most 20 needed: met)" in line
    assert "35 of 150 successes against the person case's 30 (14 / 12 / 4; at least 35 needed: met)" in line
    assert "the reading does not hold.**" in read("short", (14, 10, 10))  # 34: one short of the gain
    line = read("wide", (25, 12, 10))  # 47 of 150, but 30 points apart
    assert "(range 30 points, at most 20 needed: not met)" in line and "the reading does not hold.**" in line
