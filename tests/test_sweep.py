"""The sweep engine (common/sweep.py, scripts/sweep.py): a declared experiment expands into one
job per grid point, runs through submitit's LocalExecutor, skips finished jobs on a rerun and names
a failed job with its log. The two-job smoke sweep of the real stages runs in test_pipeline.py
(reproduce_all.sh --seeds 3)."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from common import sweep  # noqa: E402
from common.io import load_script  # noqa: E402

TOY = '''
description = "toy"
[params]
out = "OUT"
fail_at = -1
[grid]
k = [1, 2]
[job]
name = "job{k}"
run_dir = "{out}/job{k}"
commands = [["-c", "import sys; k = {k}; sys.exit(3 if k == {fail_at} else 0)"],
            ["-c", "open('{job_dir}/made', 'w').write('{k}')"]]
'''


def experiment(tmp_path) -> Path:
    path = tmp_path / "toy.toml"
    path.write_text(TOY.replace("OUT", str(tmp_path / "runs")))
    return path


def test_declared_experiment_expands_into_jobs(tmp_path):
    spec, jobs = sweep.load_experiment(str(experiment(tmp_path)), grid={"k": [1, 2, 5]})
    assert [j.name for j in jobs] == ["job1", "job2", "job5"]
    assert jobs[2].job_dir == tmp_path / "runs" / "job5"
    assert jobs[2].commands[1][1] == f"open('{tmp_path / 'runs' / 'job5'}/made', 'w').write('5')"
    with pytest.raises(sweep.SweepError, match="unknown param"):
        sweep.load_experiment(str(experiment(tmp_path)), params={"nope": 1})
    with pytest.raises(sweep.SweepError, match="no experiment"):
        sweep.load_experiment("no_such_experiment")
    # the committed experiments expand
    _, seeds = sweep.load_experiment("seeds", grid={"seed": [1, 2]})
    assert [j.job_dir for j in seeds] == [Path(f"results/cpu/seeds/seed{k}") for k in (1, 1, 2, 2)]
    # the readers find the seeds where the experiment puts them
    from common.evaluate import results
    assert [results.seed_run_dir(Path("results/cpu"), j.params["seed"]) for j in seeds] == [
        j.job_dir for j in seeds]
    assert results.seed_run_dir(Path("results/cpu"), 0) == Path("results/cpu")
    assert seeds[0].commands[0][0] == "03_train.py" and "--seed" in seeds[0].commands[0]


def test_a_case_with_its_own_grid_expands_like_the_listed_cases(tmp_path):
    """experiments/weights_grid.toml states three grids (task; beta x gamma of the proposed models;
    beta of the baselines): the same 48 jobs, in the same order and with the same names, params and
    commands, as the 24 [[case]] tables it was written as before."""
    listed = [dict(model=m, beta=b, gamma=g) for m in ("act_proposed", "cvae_lstm_proposed")
              for b in (0.3, 1, 2) for g in (0.5, 2.5, 5)]
    listed += [dict(model=m, beta=b, gamma=-1) for m in ("act", "cvae_lstm") for b in (0.3, 1, 4)]
    _, jobs = sweep.load_experiment("weights_grid")
    want = [(c, task) for c in listed for task in ("wiping", "pick_and_place")]
    assert [j.name for j in jobs] == [f"{t}_{c['model']}_b{c['beta']}_g{c['gamma']}" for c, t in want]
    assert jobs[0].name == "wiping_act_proposed_b0.3_g0.5" and jobs[-1].name == "pick_and_place_cvae_lstm_b4_g-1"
    for job, (case, task) in zip(jobs, want):
        assert job.params == {"run_dir": "results/cpu", "steps": 800, **case, "task": task,
                              "job_dir": str(job.job_dir)}
        assert job.commands[0][job.commands[0].index("--beta") + 1] == str(case["beta"])
    path = tmp_path / "clash.toml"
    path.write_text(TOY.replace("OUT", str(tmp_path)) + "[[case]]\ngrid = {k = [3]}\n")
    with pytest.raises(sweep.SweepError, match="both in a case's grid"):
        sweep.load_experiment(str(path))
    path.write_text(TOY.replace("OUT", str(tmp_path)) + "[[case]]\ngrid = {m = 3}\n")
    with pytest.raises(sweep.SweepError, match="table of lists"):
        sweep.load_experiment(str(path))


def test_grid_overrides_must_name_an_axis_with_values_of_its_kind(tmp_path):
    toml = str(experiment(tmp_path))
    with pytest.raises(sweep.SweepError, match="kk: not an axis of its"):
        sweep.load_experiment(toml, grid={"kk": [1]})  # a typo used to add an axis
    with pytest.raises(sweep.SweepError, match=r"'a' is not of its axis' kind \(int\)"):
        sweep.load_experiment(toml, grid=sweep.parse_assignments(["k=1,a"], lists=True))
    with pytest.raises(sweep.SweepError, match="k: no values"):
        sweep.load_experiment(toml, grid=sweep.parse_assignments(["k="], lists=True))
    _, jobs = sweep.load_experiment("weights_grid", grid={"task": ["wiping"]})
    assert {j.params["task"] for j in jobs} == {"wiping"}


def test_the_cli_refuses_counts_below_their_least(tmp_path):
    """--concurrency -1 used to spin forever in run_sweep's wait (no job ever ran)."""
    toml = str(experiment(tmp_path))
    for flag, value, least in (("--concurrency", "-1", 0), ("--cpus", "0", 1), ("--time-min", "0", 1),
                               ("--gpus", "-1", 0)):
        out = run_cli(toml, flag, value)
        assert out.returncode == 2 and f"{flag} must be >= {least}" in out.stderr, out.stderr
        assert not (tmp_path / "runs").exists()
    with pytest.raises(sweep.SweepError, match="concurrency must be >= 1"):
        sweep.run_sweep([], executor=None, concurrency=0)


def run_cli(*args):
    return subprocess.run([sys.executable, str(ROOT / "scripts" / "sweep.py"), *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)


def test_local_sweep_runs_skips_finished_jobs_and_names_a_failure(tmp_path):
    toml = str(experiment(tmp_path))
    first = run_cli(toml, "--concurrency", "2")
    assert first.returncode == 0, first.stdout + first.stderr
    assert "2 done, 0 skipped, 0 failed" in first.stdout
    assert (tmp_path / "runs" / "job2" / "made").read_text() == "2"
    assert '"status": "done"' in (tmp_path / "runs" / "job1" / "sweep_job1.json").read_text()
    again = run_cli(toml)
    assert "0 done, 2 skipped, 0 failed" in again.stdout
    # a changed job (other commands) is not "done"; its first command fails: named, with its log
    failed = run_cli(toml, "--set", "fail_at=2")
    assert failed.returncode == 1
    assert "failed job job2" in failed.stderr and "job2/sweep_job2.log" in failed.stderr
    assert "exited 3" in failed.stdout
    assert "1 done, 0 skipped, 1 failed" in failed.stdout  # job1 reran with its new commands


def test_weights_grid_selection_rule_reads_validation_windows_only(tmp_path):
    """A setting that does not tie its latents to their directives is not chosen even with the
    lowest L_rec; among those that do, the lowest L_rec is."""
    import json
    wg = load_script(ROOT / "scripts" / "weights_grid.py", "weights_grid")
    run = tmp_path / "run"

    def write(task, model, beta, gamma, rec, kl, rho):
        out = run / "weights_grid" / f"{task}_b{beta}_g{gamma}" / "checkpoints" / task / model
        out.mkdir(parents=True)
        per_dim = {f"z{k}": {"kl": kl[k - 1], "sigma": 0.5,
                             "spearman": {"physical": rho[0] if k == 1 else 0.0,
                                          "temporal": rho[1] if k == 2 else 0.0}} for k in (1, 2, 3)}
        (out / "latents.json").write_text(json.dumps({"per_dim": per_dim}))
        (out / "log.jsonl").write_text(json.dumps({"step": 800, "split": "val", "rec": rec,
                                                   "kl": sum(kl), "modi": 0.6}) + "\n")
    write("wiping", "act_proposed", 1, 0.5, 0.150, (0.0, 0.0, 0.0), (0.1, 0.1))  # collapsed
    write("wiping", "act_proposed", 0.3, 2.5, 0.140, (1.2, 1.1, 0.0), (-0.85, 0.90))  # tied
    write("wiping", "act_proposed", 0.3, 5, 0.120, (1.3, 1.2, 0.0), (-0.85, 0.70))  # z2 not tied
    write("wiping", "act_proposed", 1, 2.5, 0.145, (0.9, 0.8, 0.0), (-0.82, 0.88))  # tied, worse
    write("wiping", "act", 4, -1, 0.150, (0.0, 0.0, 0.0), (0.0, 0.0))  # collapsed baseline
    frame = wg.summarise(str(run))
    prop = frame[frame.model == "act_proposed"].set_index(["beta", "gamma"])
    assert list(prop.loc[prop.selected].index) == [(0.3, 2.5)]
    assert not prop.loc[(0.3, 5.0), "qualifies"] and not prop.loc[(1.0, 0.5), "qualifies"]
    assert not frame[frame.model == "act"].selected.any()  # none open: the paper's beta stays
    md = wg.markdown(frame, str(run))
    assert md.index("SELECTION RULE") < md.index("| task |") and "**selected**" in md
    assert "- wiping/ACT (Proposed): **selected beta = 0.3, gamma = 2.5**" in md
    assert "3 of 4 settings qualify" not in md and "2 of 4 settings qualify" in md
    assert "- wiping/ACT: none qualifies, so the paper's weights stay. Of 1 settings: every setting's total KL" in md


def test_only_runs_the_named_jobs(tmp_path):
    path = experiment(tmp_path)
    out = subprocess.run([sys.executable, str(ROOT / "scripts/sweep.py"), str(path), "--dry-run",
                          "--only", "job2"], capture_output=True, text=True)
    assert out.returncode == 0 and "job2:" in out.stdout and "job1:" not in out.stdout
    none = subprocess.run([sys.executable, str(ROOT / "scripts/sweep.py"), str(path), "--dry-run",
                           "--only", "nope*"], capture_output=True, text=True)
    assert none.returncode == 2 and "no job" in none.stderr


def test_demos_ablation_declares_every_setting_with_its_flags():
    """experiments/demos_ablation.toml: one job per (case, task, model), each collecting with its
    case's habits stated in full (base: every habit off; person: PERSON_HABITS, whatever
    01_collect.py's defaults are), and rolling out the starts with both finger modes."""
    from common.sim import scripted_operator as op
    collect = load_script(ROOT / "01_collect.py", "collect_stage")
    spec, jobs = sweep.load_experiment("demos_ablation")
    cases = [c["case"] for c in spec["case"]]
    assert len(jobs) == len(cases) and cases[0] == "base"
    habits = {j.name: collect.parse_args(j.commands[0][1:]).habits() for j in jobs}
    person = op.PERSON_HABITS
    assert habits["base_pick_and_place_act"] == op.Habits(hesitation_s=person.hesitation_s)
    got = habits["person_pick_and_place_act"]
    assert (got.settle_s, got.noise_m, got.phase_jitter, got.hesitation_p) == (
        person.settle_s, person.noise_m, person.phase_jitter, person.hesitation_p)
    assert habits["person_no_noise_pick_and_place_act"].noise_m == 0.0
    assert habits["person_no_settle_pick_and_place_act"].settle_s == (0.0, 0.0)
    cmds = next(j for j in jobs if j.name == "person_pick_and_place_act").commands
    rollouts = [c for c in cmds if c[0] == "04_rollout.py"]
    assert len(rollouts) == 2 and all("--sets" in c and "0" in c for c in rollouts)
    assert rollouts[1][rollouts[1].index("--finger") + 1] == "latch"
    _, more = sweep.load_experiment("demos_ablation", grid={"model": ["act", "cvae_lstm"]})
    assert len(more) == 2 * len(cases)


def test_objective_is_evaluated_at_each_weights_from_the_logged_terms(tmp_path):
    """scripts/objective.py: L_rec + beta KL + gamma L_modi of each solution's last validation pass,
    at the paper's weights and at the tuned ones; open = KL > 0.1 nats on both constrained dims."""
    import json
    ob = load_script(ROOT / "scripts" / "objective.py", "objective")
    run = tmp_path / "run"

    def write(out, rec, kl, modi, extra=None):
        out.mkdir(parents=True)
        (out / "latents.json").write_text(json.dumps({"per_dim": {f"z{k}": {"kl": kl[k - 1]} for k in (1, 2, 3)}}))
        rows = [{"step": 100, "split": "val", "rec": 9.0, "kl": 9.0, "modi": 9.0},  # not the last
                {"step": 3200, "split": "train", "rec": 8.0, "kl": 8.0, "modi": 8.0},
                {"step": 3200, "split": "val", "rec": rec, "kl": sum(kl), "modi": modi}]
        (out / "log.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
        if extra:
            (out / "tuned.json").write_text(json.dumps(extra))
    write(run / "checkpoints" / "wiping" / "act_proposed", 0.25, (1e-5, 1e-5, 0.0), 1.43)  # collapsed
    write(run / "tuned" / "checkpoints" / "wiping" / "act_proposed", 0.22, (1.5, 1.0, 0.0), 0.60,
          {"beta": 0.3, "gamma": 2.5})
    write(run / "weights_grid" / "wiping_b2_g5" / "checkpoints" / "wiping" / "act_proposed", 0.3,
          (0.05, 2.0, 0.0), 0.5)
    frame, tuned_w = ob.solutions(run, "wiping", "act_proposed")
    assert tuned_w == (1.0, 0.3, 2.5) and list(frame.solution) == ["paper weights", "tuned", "grid"]
    paper_w, tuned_r = frame.iloc[0], frame.iloc[1]
    assert paper_w["objective_paper"] == pytest.approx(0.25 + 2e-5 + 0.5 * 1.43)
    assert tuned_r["objective_paper"] == pytest.approx(0.22 + 2.5 + 0.5 * 0.60)  # opening costs
    assert tuned_r["objective_tuned"] == pytest.approx(0.22 + 0.3 * 2.5 + 2.5 * 0.60)
    assert list(frame.open) == [False, True, False]  # the grid row: z1 below 0.1 nats
    assert (frame.iloc[2]["trained_beta"], frame.iloc[2]["trained_gamma"]) == (2.0, 5.0)
    md = ob.markdown(frame, "wiping", "act_proposed", tuned_w, run)
    assert "objective at the tuned β = 0.3, γ = 2.5" in md and "lower objective: paper weights" in md
    wg = load_script(ROOT / "scripts" / "weights_grid.py", "weights_grid")
    assert ob.KL_OPEN == wg.KL_OPEN  # "open" means the same in the objective and the selection rule
    (run / "empty").mkdir()
    (run / "empty" / "log.jsonl").write_text(json.dumps({"step": 64, "split": "train", "rec": 1.0}) + "\n")
    with pytest.raises(ob.StageError, match="no validation pass"):
        ob.last_validation(run / "empty" / "log.jsonl")


def test_seeds_and_tuned_experiments_cover_both_tasks_and_every_model():
    _, jobs = sweep.load_experiment("seeds")
    assert sorted(j.name for j in jobs) == sorted(f"seed{s}_{t}" for s in (1, 2) for t in
                                                  ("wiping", "pick_and_place"))
    assert all("--task" in j.commands[0] and "--seed" in j.commands[0] for j in jobs)
    _, jobs = sweep.load_experiment("tuned")
    assert len(jobs) == 8 and {j.job_dir.name for j in jobs} == {"tuned"}
    assert all(j.commands[0][0] == "scripts/tuned.py" for j in jobs)


def test_weights_arms_rule_pools_seeds_and_prefers_the_simpler_arm(tmp_path):
    """scripts/weights_arms.py table: each arm pooled over the baselines' pick-and-place seeds;
    the most successes wins unless a simpler arm is within RULE_MARGIN; incomplete: no choice."""
    import pandas as pd
    wa = load_script(ROOT / "scripts" / "weights_arms.py", "weights_arms")
    run = tmp_path / "run"

    def write(model, seed, arm, ok, step=3200):
        out = run / wa.PILOTS / f"pick_and_place_{model}_seed{seed}" / "dev_starts"
        out.mkdir(parents=True, exist_ok=True)
        pd.DataFrame([dict(task="pick_and_place", model=model, seed=seed, arm=arm, step=step,
                           budget=3200, start=i, start_seed=71000 + i, success=i < ok,
                           failure_reason="" if i < ok else "block missed", duration_s=9.0,
                           weights_digest="x") for i in range(50)]).to_csv(
            out / f"{arm}_{step:05d}.csv", index=False)
    # pooled over 6 trainings: last 120, mean 200, ema 205, decay 150 -> mean (within 9 of ema)
    for model in ("act", "cvae_lstm"):
        for seed in (0, 1, 2):
            for arm, ok in (("last", 20), ("mean", 33 + (seed == 0) * 2), ("ema", 34 + (seed == 0)),
                            ("decay", 25)):
                write(model, seed, arm, ok)
    write("act", 0, "last", 5, step=320)  # a spread point: not an arm at the budget
    wa.main(["table", "--run-dir", str(run)])
    md = (run / "tables" / "weights_arms.md").read_text()
    final = pd.read_csv(run / "tables" / "weights_arms.csv")
    assert set(final["step"]) == {3200} and len(final) == 24
    chosen, line = wa.rule_choice(final)
    assert chosen == "mean" and "mean 202/300" in line and "ema 206/300" in md
    spread = pd.read_csv(run / "tables" / "checkpoint_spread.csv")
    assert set(spread["step"]) == {320, 3200} and set(spread["model"]) == {"act"}
    # the best arm alone when no simpler one is close
    for model in ("act", "cvae_lstm"):
        for seed in (0, 1, 2):
            write(model, seed, "mean", 20)
    wa.main(["table", "--run-dir", str(run)])
    assert wa.rule_choice(pd.read_csv(run / "tables" / "weights_arms.csv"))[0] == "ema"
    # a missing training: the rule is not applied
    (run / wa.PILOTS / "pick_and_place_cvae_lstm_seed2" / "dev_starts" / "decay_03200.csv").unlink()
    wa.main(["table", "--run-dir", str(run)])
    assert wa.rule_choice(pd.read_csv(run / "tables" / "weights_arms.csv"))[0] is None
    assert "not applied yet" in (run / "tables" / "weights_arms.md").read_text()


def test_weights_arms_reuses_a_development_start_file_only_under_the_same_numerics(tmp_path, monkeypatch):
    """scripts/weights_arms.py keeps a dev_starts file of the same weights only when it was rolled
    out under the evaluation numerics in force: a float32-era file (no eval_numerics column) or
    another dtype is rolled out again, not mixed in."""
    import pandas as pd
    import torch
    wa = load_script(ROOT / "scripts" / "weights_arms.py", "weights_arms")
    calls = []

    def fake_batch(task, policy, specs):
        calls.append(len(specs))
        return [dict(failure_reason="", duration_s=1.0) for _ in specs]

    class Net:
        def load_state_dict(self, state):
            pass

    from common.evaluate import rollout
    numerics = rollout.eval_numerics()
    monkeypatch.setattr(rollout, "run_batch", fake_batch)
    monkeypatch.setattr(wa.models, "Policy", lambda ckpt, net: None)
    ckpt = dict(task="pick_and_place", model_name="act", seed=0, budget=3200)
    state = {"w": torch.ones(3)}
    first = wa.roll_dev_starts(tmp_path, ckpt, Net(), "ema", 3200, state)
    assert len(calls) == 1 and set(first["eval_numerics"]) == {numerics}
    wa.roll_dev_starts(tmp_path, ckpt, Net(), "ema", 3200, state)
    assert len(calls) == 1  # the same weights and numerics: kept
    path = tmp_path / "dev_starts" / "ema_03200.csv"
    pd.read_csv(path).drop(columns="eval_numerics").to_csv(path, index=False)  # as before acf2fbc
    wa.roll_dev_starts(tmp_path, ckpt, Net(), "ema", 3200, state)
    assert len(calls) == 2
    monkeypatch.setattr(rollout, "eval_numerics", lambda: "float32 decoder, command grid 1e-05")
    wa.roll_dev_starts(tmp_path, ckpt, Net(), "ema", 3200, state)
    assert len(calls) == 3
    wa.roll_dev_starts(tmp_path, ckpt, Net(), "ema", 3200, {"w": torch.zeros(3)})  # other weights
    assert len(calls) == 4


def test_weights_arms_rule_over_two_sets_of_the_same_jobs(tmp_path):
    """weights_arms.py table --pool-with: the rule applied to each arm's successes summed over two
    sets of the same jobs (the pilots and their machine twins); a set short of a job: no choice."""
    import pandas as pd
    wa = load_script(ROOT / "scripts" / "weights_arms.py", "weights_arms")
    run = tmp_path / "run"

    def write(pilots, model, seed, arm, ok):
        out = run / pilots / f"pick_and_place_{model}_seed{seed}" / "dev_starts"
        out.mkdir(parents=True, exist_ok=True)
        pd.DataFrame([dict(task="pick_and_place", model=model, seed=seed, arm=arm, step=3200, budget=3200,
                           start=i, start_seed=71000 + i, success=i < ok, failure_reason="" if i < ok else "x",
                           duration_s=9.0, weights_digest="x") for i in range(50)]).to_csv(
            out / f"{arm}_03200.csv", index=False)
    # first set: ema 30 x 6 = 180 beats decay 150; second: decay 40 x 6 = 240 beats ema 20 x 6 = 120
    for model in ("act", "cvae_lstm"):
        for seed in (0, 1, 2):
            for arm, a, b in (("last", 10, 10), ("mean", 10, 10), ("ema", 30, 20), ("decay", 25, 40)):
                write(wa.PILOTS, model, seed, arm, a)
                write("pilots/twins", model, seed, arm, b)
    wa.main(["table", "--run-dir", str(run)])
    assert wa.rule_choice(pd.read_csv(run / "tables" / "weights_arms.csv"))[0] == "ema"
    wa.main(["table", "--run-dir", str(run), "--pilots", "pilots/twins", "--name", "twins",
             "--pool-with", "weights_arms"])
    assert wa.rule_choice(pd.read_csv(run / "tables" / "twins.csv"))[0] == "decay"
    both = pd.read_csv(run / "tables" / "twins_combined.csv").set_index("arm")
    assert both.loc["ema", "both"] == 300 and both.loc["decay", "both"] == 390 and both.loc["decay", "n"] == 600
    md = (run / "tables" / "twins.md").read_text()
    assert "chosen `decay`" in md.splitlines()[0] and "decay 390/600 (150 + 240)" in md
    (run / "pilots/twins" / "pick_and_place_act_seed1" / "dev_starts" / "mean_03200.csv").unlink()
    wa.main(["table", "--run-dir", str(run), "--pilots", "pilots/twins", "--name", "twins",
             "--pool-with", "weights_arms"])
    assert "not applied" in (run / "tables" / "twins.md").read_text().splitlines()[0]


def test_a_job_folder_gives_its_seed():
    assert sweep.job_seed(Path("runs/x/pick_and_place_act_seed2")) == 2
    assert sweep.job_seed("pick_and_place_cvae_lstm_seed10") == 10
    with pytest.raises(sweep.SweepError):
        sweep.job_seed("pick_and_place_act_seed")
    with pytest.raises(sweep.SweepError):
        sweep.job_seed("seed2_pick_and_place")
