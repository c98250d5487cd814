"""Every stage's command line, by subprocess: --help describes every flag, and bad input (an
unknown task / model / profile, a bad number, a missing input) is refused in one line, exit 2,
before anything is written. The flags come from each stage's config dataclass (common/cli.py)."""

import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest

from common import cli
from common.io import load_script
from helpers import one_line_error, run_stage as run

ROOT = Path(__file__).resolve().parent.parent
STAGES = ("01_collect", "02_label", "03_train", "04_rollout", "05_tables")


def load(stage: str):
    return load_script(ROOT / f"{stage}.py", f"stage_{stage}")


def config_class(mod):
    return getattr(mod, "TrainConfig", None) or mod.Config


@pytest.mark.parametrize("stage", STAGES)
def test_help_describes_every_flag(stage):
    proc = run(stage, "--help")
    assert proc.returncode == 0, proc.stderr
    cls = config_class(load(stage))
    docs = cli.field_docs(cls)
    for f in dataclasses.fields(cls):
        if f.init and f.metadata.get("cli", True):
            assert f.name in docs, f"{stage}: field {f.name} has no docstring"
            singular = {"tasks": "task", "models": "model"}.get(f.name, f.name)
            assert "--" + singular.replace("_", "-") in proc.stdout, (stage, f.name)


@pytest.mark.parametrize("stage", STAGES)
@pytest.mark.parametrize("args, word", [(("--task", "juggling"), "juggling"),
                                        (("--profile", "huge"), "huge")])
def test_unknown_choices_are_refused(stage, args, word, tmp_path):
    line = one_line_error(run(stage, "--run-dir", str(tmp_path / "run"), *args))
    assert word in line
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("stage", ("03_train", "04_rollout"))
def test_unknown_model_is_refused(stage, tmp_path):
    assert "nope" in one_line_error(run(stage, "--run-dir", str(tmp_path), "--model", "nope"))


@pytest.mark.parametrize("stage, flag", [("01_collect", "--seed"), ("02_label", "--val-fraction"),
                                         ("03_train", "--steps"), ("04_rollout", "--threads"),
                                         ("05_tables", "--run-dir")])
def test_a_bad_number_is_refused(stage, flag, tmp_path):
    if flag == "--run-dir":  # 05 has no numeric flag: a run dir that is a file instead
        blocker = tmp_path / "a_file"
        blocker.write_text("x")
        one_line_error(run(stage, flag, str(blocker)))
    else:
        assert "twelve" in one_line_error(run(stage, "--run-dir", str(tmp_path), flag, "twelve"))


@pytest.mark.parametrize("stage, flag, value", [("03_train", "--steps", "-5"), ("03_train", "--threads", "0"),
                                                ("03_train", "--beta", "-2"), ("03_train", "--lr", "0"),
                                                ("04_rollout", "--threads", "0"), ("04_rollout", "--starts", "-3"),
                                                ("04_rollout", "--jobs", "-1"),
                                                *((s, "--seed", "-1") for s in STAGES[:4])])
def test_an_out_of_range_number_is_refused(stage, flag, value, tmp_path):
    """Numbers that once ran as the default (--steps -5) or died in a traceback (--threads 0;
    01_collect's --seed -1 in numpy's, after it had made the run dir)."""
    line = one_line_error(run(stage, "--profile", "smoke", "--run-dir", str(tmp_path / "run"), flag, value))
    assert flag in line and value in line
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("script, flag, value, least", [("ensembles", "--threads", "0", 1),
                                                        ("oracle", "--sets", "-1", 0),
                                                        ("seed_factors", "--permutations", "5", 100)])
def test_the_scripts_refuse_a_count_below_its_least(script, flag, value, least, tmp_path):
    """scripts/ensembles.py --threads 0 died in torch's traceback; oracle's --sets and seed_factors'
    --permutations took any integer. Every output path is sent to tmp_path: nothing is written."""
    out = tmp_path / "out"
    paths = {"ensembles": ["--table-only", "--pilots", str(out), "--tables", str(out)],
             "oracle": ["--run-dir", str(out)], "seed_factors": ["--tables", str(out), "--run-dir", str(out)]}
    line = one_line_error(run(f"scripts/{script}", *paths[script], flag, value))
    assert line == f"error: {flag} must be >= {least}, got {value}"
    assert not out.exists()


@pytest.mark.parametrize("stage, needs", [("02_label", "01_collect"), ("03_train", "02_label"),
                                          ("04_rollout", "03_train"), ("05_tables", "")])
def test_a_missing_input_is_refused(stage, needs, tmp_path):
    (tmp_path / "run").mkdir()
    line = one_line_error(run(stage, "--profile", "smoke", "--run-dir", str(tmp_path / "run")))
    assert needs in line
    assert sorted(p.name for p in (tmp_path / "run").rglob("*")) == []


@pytest.mark.parametrize("args, words", [(("--seeds", "0"), "1 or more (got 0)"),
                                         (("--seeds", "two"), "(got two)"),
                                         (("--seeds",), "--seeds needs a value"),
                                         (("--run-dir", "--seeds", "2"), "--run-dir needs a value"),
                                         (("--profile", "huge"), "unknown profile huge"),
                                         (("--fast",), "unknown argument --fast")])
def test_reproduce_all_refuses_bad_arguments_before_it_runs(args, words, tmp_path):
    """A bad --seeds once ran the whole cpu pipeline as if it were 1: now every argument is checked
    first, in one line, exit 2, and nothing is written (not even the run dir or its timings)."""
    run_dir = tmp_path / "run"
    proc = subprocess.run(["bash", str(ROOT / "reproduce_all.sh"), "--run-dir", str(run_dir), *args],
                          cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert words in one_line_error(proc)
    assert proc.stdout == "" and not run_dir.exists()


def test_reproduce_all_help_is_its_whole_header():
    proc = subprocess.run(["bash", str(ROOT / "reproduce_all.sh"), "--help"], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 0
    lines = (ROOT / "reproduce_all.sh").read_text().splitlines()
    header = lines[1:next(i for i, line in enumerate(lines) if i and not line.startswith("#"))]
    assert proc.stdout.splitlines() == header and "--tune" in proc.stdout and "--seeds N" in proc.stdout


def test_collect_refuses_an_unwritable_run_dir(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    one_line_error(run("01_collect", "--profile", "smoke", "--task", "wiping", "--run-dir",
                       str(blocker / "run")))
    assert blocker.read_text() == "not a folder"


def test_collect_needs_overwrite_to_replace_a_task_folder(tmp_path):
    task_dir = tmp_path / "data" / "wiping"
    task_dir.mkdir(parents=True)
    (task_dir / "keep.txt").write_text("mine")
    line = one_line_error(run("01_collect", "--profile", "smoke", "--task", "wiping", "--run-dir",
                              str(tmp_path)))
    assert "--overwrite" in line
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["data", "keep.txt", "wiping"]
    assert (task_dir / "keep.txt").read_text() == "mine"


def test_a_config_parses_back_from_its_flags(tmp_path):
    train = load("03_train")
    cfg = train.TrainConfig(run_dir=tmp_path, profile="smoke", task="wiping", steps=7, resume=True,
                            lr=3e-4)
    again = train.parse_args(cli.to_argv(cfg))
    assert again == cfg and isinstance(again.run_dir, Path)
    rollout = load("04_rollout")
    cfg = rollout.Config(profile="smoke", run_dir=tmp_path, tasks=("wiping",), models=("act", "cvae_lstm"))
    assert rollout.parse_args(cli.to_argv(cfg, {"tasks": "task", "models": "model"})) == cfg
    tables = load("05_tables")
    cfg = tables.Config(run_dir=tmp_path, extra_run_dirs=(tmp_path / "a", tmp_path / "b"))
    assert tables.parse_args(cli.to_argv(cfg)).extra_run_dirs == cfg.extra_run_dirs


@pytest.mark.parametrize("stage", ["01_collect", "04_rollout"])
def test_the_rendering_stages_pick_headless_gl_when_none_is_set(stage):
    """Without MUJOCO_GL, mujoco would choose GLFW, which needs a display and aborts the process on
    a server; the stages that draw frames set egl before mujoco is first imported."""
    import os
    import subprocess
    code = (f"import importlib.util, sys; spec = importlib.util.spec_from_file_location('s', "
            f"{str(ROOT / (stage + '.py'))!r}); m = importlib.util.module_from_spec(spec); "
            f"sys.modules['s'] = m; spec.loader.exec_module(m); import os, mujoco; "
            f"print(os.environ['MUJOCO_GL'], getattr(mujoco, 'GLContext', None))")
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    env["PYTHONPATH"] = str(ROOT)
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split()[:2] == ["egl", "<class"] and "mujoco.egl" in proc.stdout
    env["MUJOCO_GL"] = "disable"  # a choice the user made is kept
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["disable", "None"]
