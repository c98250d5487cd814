"""A person at the leader (scripts/demonstrate.py, `01_collect.py --operator person`): a timed key
script standing in for the person records a successful wiping and pick-and-place demo in the demo
format, which 02_label.py labels alone or beside the script's; the leader resists a press; bad key
scripts and failed saves end in one line and overwrite nothing; under Xvfb, real keys sent to the
viewer window record an episode."""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from common.io import StageError, load_script
from common.sim import robot, tasks
from helpers import (NO_X_TOOLS, exited_cleanly, have_x_tools, one_line_error, press, run_stage,  # noqa: E402
                     saved_screenshot, screen, viewer_client, xvfb)

ROOT = Path(__file__).resolve().parents[1]
dm = load_script(ROOT / "scripts" / "demonstrate.py", "demonstrate")

# Seed 0, reset 0: the eraser 4 mm behind and 4 mm right of its nominal place, the hand's target
# starting 1.2 cm behind and 1.1 cm above the grasp. Forward and down onto the eraser, close, press
# 3 cm below the board (about 11 N through the arm spring), then three wiping cycles of +-9 cm at
# 0.2 m/s: strong and fast.
WIPE = ("0:level physical=strong; 0:level temporal=fast; 0.2:rec; 0.2:forward 0.12; 0.2:down 0.12; "
        "0.8:close; 1.5:down 0.3; 1.5:speed 0.2; 1.6:left 0.45; 2.05:right 0.9; 2.95:left 0.9; "
        "3.85:right 0.9; 4.75:left 0.9; 5.65:right 0.9; 6.55:left 0.9; 7.45:right 0.45; 8.2:save")
# Up, back over the block, down, close, lift, carry to the right-hand area, lower, open, retreat.
PICK = ("0:level temporal=fast; 0:level spatial=right; 0.2:rec; 0.2:up 0.6; 0.8:back 0.66; "
        "0.8:right 0.1; 1.5:down 0.79; 2.5:close; 3.1:up 0.95; 4.1:forward 0.93; 4.1:right 1.12; "
        "5.3:down 0.93; 6.4:open; 7.0:up 0.5; 7.6:save")


def person(run_dir: Path, task: str, keys: str) -> subprocess.CompletedProcess:
    return run_stage("01_collect", "--operator", "person", "--task", task, "--run-dir", str(run_dir),
                     "--keys", keys)


def load(path: Path) -> dict:
    with np.load(path, allow_pickle=False) as f:
        return {k: f[k] for k in f.files}


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """Both key-script demos, recorded through 01_collect.py into one person-only run dir."""
    run = tmp_path_factory.mktemp("person")
    procs = {task: person(run, task, keys) for task, keys in (("wiping", WIPE), ("pick_and_place", PICK))}
    return run, procs


def test_key_script_demos_pass_the_success_check(recorded):
    run, procs = recorded
    for task, proc in procs.items():
        assert proc.returncode == 0, proc.stderr
        assert "1 takes saved, 1 successful (episode_0000)" in proc.stdout
        ep = load(run / "data" / task / "demos" / "episode_0000.npz")
        assert ep["success"] and ep["failure_reason"] == "" and tasks.check(task, ep) == ""
        assert str(ep["operator"]) == "person" and ep["hand_target"].shape == (len(ep["time_s"]), 3)
        assert ep["state"].shape == ep["leader_state"].shape == (len(ep["time_s"]), 24)
        assert np.allclose(np.diff(ep["time_s"]), 0.04)
        assert list(ep["seed"]) == [0, dm.PERSON_SEED_KIND, 0]
        log = json.loads((run / "data" / task / "person.json").read_text())
        assert [t["file"] for t in log["takes"]] == ["episode_0000.npz"] and log["takes"][0]["success"]
        assert json.loads((run / "data" / task / "meta.json").read_text())["operator"] == "person"
    wipe = load(run / "data" / "wiping" / "demos" / "episode_0000.npz")
    assert (wipe["directive"] == [1.0, 1.0]).all()  # strong, fast: the labels the keys set
    # The features the labels claim (the script's strong / fast reference means: -2.07 N m, 5.8 s).
    assert wipe["feature_physical"] < -1.8 and wipe["feature_temporal"] < 7.0
    pick = load(run / "data" / "pick_and_place" / "demos" / "episode_0000.npz")
    assert (pick["directive"] == [1.0, 1.0]).all()  # fast, right
    assert tasks.placement_area(pick["object_pos"][-1, :2]) == 1.0


def test_the_leader_resists_a_press(recorded):
    """4-channel control: while the target is 2-3 cm under the board, the follower stops on the
    eraser, presses (tau4 well below its free-space value) and the leader stands where the follower
    does, instead of following the target down."""
    run, _ = recorded
    ep = load(run / "data" / "wiping" / "demos" / "episode_0000.npz")
    held = ep["held"] & (ep["hand_target"][:, 2] < robot.BOARD_TOP - 0.005)
    assert held.sum() > 100
    sunk = ep["hand_pos"][held, 2] - ep["hand_target"][held, 2]
    assert sunk.min() > 0.015  # the hand stays above its target
    assert np.abs(ep["leader_state"][held, :7] - ep["state"][held, :7]).max() < 0.05  # rad
    assert np.median(ep["state"][held, tasks.TAU4]) < -1.0  # N m: pressing


def test_02_label_on_a_persons_demos_alone(recorded, tmp_path):
    run, _ = recorded
    proc = run_stage("02_label", "--run-dir", str(run))
    assert proc.returncode == 0, proc.stderr
    assert "(1 of 1 demos from a person)" in proc.stdout
    for task in ("wiping", "pick_and_place"):
        with np.load(run / "datasets" / f"{task}.npz", allow_pickle=False) as f:
            assert len(f["starts"]) > 100


def test_a_persons_demo_goes_after_the_scripts_and_both_are_labelled(tmp_path):
    proc = run_stage("01_collect", "--profile", "smoke", "--task", "wiping", "--run-dir", str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    demos = tmp_path / "data" / "wiping" / "demos"
    scripted = {p.name: p.read_bytes() for p in demos.glob("*.npz")}
    meta = (tmp_path / "data" / "wiping" / "meta.json").read_bytes()
    assert sorted(scripted) == ["episode_0000.npz", "episode_0001.npz"]
    proc = person(tmp_path, "wiping", WIPE)
    assert proc.returncode == 0, proc.stderr
    assert "episode_0002" in proc.stdout
    assert {n: (demos / n).read_bytes() for n in scripted} == scripted  # nothing rewritten
    assert (tmp_path / "data" / "wiping" / "meta.json").read_bytes() == meta
    assert "operator" not in load(demos / "episode_0000.npz")
    proc = run_stage("02_label", "--run-dir", str(tmp_path), "--task", "wiping", "--profile", "smoke")
    assert proc.returncode == 0, proc.stderr
    assert "(1 of 3 demos from a person)" in proc.stdout


def test_a_failed_save_is_kept_with_its_reason_in_one_line_and_overwrites_nothing(tmp_path):
    first = one_line_error(person(tmp_path, "wiping", "0:rec; 1.0:save"))
    assert "episode_0000.npz failed its success check (eraser not grasped)" in first
    path = tmp_path / "data" / "wiping" / "demos" / "episode_0000.npz"
    kept = path.read_bytes()
    ep = load(path)
    assert not ep["success"] and ep["failure_reason"] == "eraser not grasped"
    assert "episode_0001.npz failed" in one_line_error(person(tmp_path, "wiping", "0:rec; 0.5:save"))
    assert path.read_bytes() == kept
    log = json.loads((tmp_path / "data" / "wiping" / "person.json").read_text())
    assert [(t["file"], t["success"]) for t in log["takes"]] == [("episode_0000.npz", False),
                                                                ("episode_0001.npz", False)]


@pytest.mark.parametrize("keys, says", [
    ("rec", "bad key 'rec'"),
    ("-1:rec", "TIME >= 0"),
    ("1.0:jump", "unknown action 'jump'"),
    ("1.0:level physical=hard", "level physical=weak|moderate|strong"),
    ("1.0:down x", "holds the key S seconds"),
    ("1.0:level spatial=left", "level physical="),  # wiping has no spatial directive
])
def test_a_bad_key_script_is_refused_before_anything_runs(tmp_path, keys, says):
    cfg = dm.parse_args(["--task", "wiping", "--run-dir", str(tmp_path), f"--keys={keys}"])
    with pytest.raises(StageError) as err:
        dm.run_headless(cfg)
    assert says in str(err.value) and "\n" not in str(err.value)
    assert not (tmp_path / "data").exists()


def test_out_of_order_actions_say_what_to_do(tmp_path):
    cfg = dm.parse_args(["--task", "pick_and_place", "--run-dir", str(tmp_path)])
    s = dm.Session(cfg)
    for action, says in (("save", "nothing recorded"), ("stop", "not recording"),
                         ("discard", "no take")):
        with pytest.raises(StageError, match=says):
            s.apply(action)
    s.apply("rec")
    s.tick()
    s.apply("reset")  # stops the take; it waits
    with pytest.raises(StageError, match="save or discard it first"):
        s.apply("rec")
    s.apply("discard")
    s.apply("rec")
    assert s.recording and not (tmp_path / "data").exists()
    # the session's one-line error through the entry point, before any tick
    assert one_line_error(person(tmp_path, "wiping", "0:save")).startswith("error: save: nothing recorded")


def test_keys_move_the_target_at_the_jog_speed_and_the_mouse_moves_only_the_leader(tmp_path):
    s = dm.Session(dm.parse_args(["--task", "wiping", "--run-dir", str(tmp_path)]))
    p0 = s.target.p.copy()
    s.apply("left 0.5")  # 5 cm at 0.1 m/s: 0.5 s
    s.apply("up")  # one press: 2 cm
    for _ in range(6):
        s.tick()
    # the target is last asked for at 0.23 s (every 10 ms of the 40 ms ticks): 2.3 cm of the 5
    assert s.target.p[1] - p0[1] == pytest.approx(0.023)
    for _ in range(10):
        s.tick()
    assert s.target.p - p0 == pytest.approx([0.0, 0.05, 0.02])
    # The leader's hand went with it, and the follower's with the leader.
    assert s.hand.leader_hand() == pytest.approx(s.target.p, abs=0.01)
    assert s.sim.d.site_xpos[s.sim.scene.grasp_site] == pytest.approx(s.target.p, abs=0.01)
    # The viewer's mouse: a force on the leader's hand lifts it and the target follows; one on
    # the follower or the object is taken away.
    m, d = s.sim.m, s.sim.d
    before = s.target.p.copy()
    for _ in range(10):
        d.xfrc_applied[m.body("l_link7").id, 2] = 8.0  # N up, as sync() puts it
        d.xfrc_applied[m.body("object").id, 2] = 5.0
        s.mouse(True, m.body("l_link7").id)
        assert d.xfrc_applied[m.body("object").id, 2] == 0.0
        s.tick()
    assert s.target.p[2] > before[2] + 0.01
    s.mouse(True, m.body("l_link7").id)
    assert s.target.p == pytest.approx(s.hand.leader_hand(), abs=1e-12)  # no pull back
    s.mouse(False, -1)  # let go: the target stays where the mouse left the hand
    s.tick()
    assert s.target.p[2] > before[2] + 0.01


@pytest.mark.skipif(not have_x_tools(), reason=NO_X_TOOLS)
def test_real_keys_in_the_viewer_window_record_an_episode(tmp_path):
    """Under Xvfb: 9 (physical strong), Enter (record), Down (back), Enter (stop), End (save).
    The take cannot succeed in a second; it is kept with its reason, and the window stays up."""
    with xvfb() as env:
        env.pop("MUJOCO_GL")  # as a person starts it: 01_collect.py must leave GLFW to the viewer
        argv = [str(ROOT / "01_collect.py"), "--operator", "person", "--task", "wiping",
                "--run-dir", str(tmp_path), "--duration", "5", "--plain-render"]
        with viewer_client(argv, env) as proc:
            press(env, "9", "Return", "Down", "Down")
            time.sleep(1.0)
            shot = screen(env)
            press(env, "Return", "End")
            out = exited_cleanly(proc)
    saved_screenshot(shot, tmp_path / "screenshot.png")
    assert "1 takes saved, 0 successful (episode_0000)" in out
    ep = load(tmp_path / "data" / "wiping" / "demos" / "episode_0000.npz")
    assert str(ep["operator"]) == "person" and not ep["success"] and ep["failure_reason"]
    assert (ep["directive"][:, 0] == 1.0).all() and (ep["directive"][:, 1] == 0.5).all()
    assert len(ep["time_s"]) > 10
    # The two presses of Down moved the target 4 cm back.
    assert ep["hand_target"][-1, 0] == pytest.approx(ep["hand_target"][0, 0] - 0.04, abs=1e-6)
