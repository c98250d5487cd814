"""scripts/steer.py: the keys move z_cmd in the model's orientation, a collapsed latent does not
steer, a scripted switch to "fast" shortens CVAE-LSTM (Proposed)'s wiping half-period, the headless
outputs are written, and (under Xvfb) a key sent to the real viewer window changes z_cmd."""

import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from common.sim import tasks
from common.io import StageError, load_script
from helpers import NO_X_TOOLS, exited_cleanly, have_x_tools, press, saved_screenshot, screen, viewer_client, xvfb

ROOT = Path(__file__).resolve().parents[1]
RUN_DIR = ROOT / "results" / "cpu"
WEIGHTS = RUN_DIR / "checkpoints" / "wiping" / "cvae_lstm_proposed" / "weights.pt"
steer = load_script(ROOT / "scripts" / "steer.py", "steer")

needs_weights = pytest.mark.skipif(not WEIGHTS.exists(), reason=f"{WEIGHTS} not committed here")


def cfg(**kw):
    return steer.parse_args([f"--run-dir={RUN_DIR}"] + [f"--{k.replace('_', '-')}={v}" for k, v in kw.items()])


def test_parse_keys():
    assert steer.parse_keys("8.0:z2=fast; 2.0:z1=strong;") == [(2.0, "z1=strong"), (8.0, "z2=fast")]
    with pytest.raises(StageError):
        steer.parse_keys("z1=strong")


@needs_weights
def test_levels_follow_the_committed_orientation_and_collapsed_latents_do_not_steer():
    # CVAE-LSTM (Proposed) on wiping: z1 <-> physical is mirrored (Spearman -0.84 in latents.json),
    # z2 <-> temporal is not (+0.90); z3 is unconstrained and collapsed.
    axes = steer.model_axes(RUN_DIR, "wiping", "cvae_lstm_proposed")
    assert [(a.directive, a.sign) for a in axes] == [("physical", -1), ("temporal", 1), (None, 0)]
    s = steer.open_session(cfg(task="wiping", model="cvae_lstm_proposed"))
    for action, z in (("z1=strong", (-2, 0, 0)), ("z2=fast", (-2, 2, 0)), ("z2-", (-2, 1.5, 0)),
                      ("select=1", (-2, 1.5, 0)), ("level=low", (2, 1.5, 0)), ("up", (2.5, 1.5, 0)),
                      ("z3=1", (2.5, 1.5, 0))):
        s.apply(action)
        assert tuple(s.z) == z, action
    assert "moderate" in axes[1].level_text(0.0) and "fast" in axes[1].level_text(2.0)
    # ACT (Proposed) on wiping: every latent collapsed (KL ~1e-5 nats): nothing steers.
    act = steer.open_session(cfg(task="wiping", model="act_proposed"))
    act.apply("z1=strong")
    assert tuple(act.z) == (0, 0, 0) and "does not steer" in act.message
    assert "collapsed" in act.overlay()[1]


@needs_weights
def test_scripted_fast_key_shortens_the_wiping_half_period(tmp_path):
    """Headless, the same Session.tick as live: slow, then at 11 s fast (z2 = -2 -> +2)."""
    c = cfg(task="wiping", model="cvae_lstm_proposed", keys="0:z2=slow; 11:z2=fast",
            duration=20, csv=tmp_path / "steer.csv")
    session, rows, frames = steer.run_headless(c)
    df = pd.read_csv(tmp_path / "steer.csv")
    assert len(df) == len(rows) == len(frames) == 500
    before, after = df[df.clock_s < 11.0], df[df.clock_s > 11.05]
    assert (before.z2 == -2).all() and (after.z2 == 2).all()
    assert {"half_period_s", "tau4_min_Nm", "status"} <= set(df.columns)
    ep = session.episode()
    grasp = session.env.grasp_t
    # Grasped early enough to leave at least 4 s of slow wiping (two half-periods) before the
    # switch; a person's demos settle before closing, so the grasp comes later than the clean
    # operator's did (measured 5.2 s against 3.4 s on earlier weights; 2.8 s on the EMA weights).
    assert grasp is not None and grasp < 7.0
    r = tasks.switch_response(ep, t_switch=11.0, t_from=grasp + 1.0, settle_s=2.0)
    # The commanded direction: fast = a shorter half-period (measured 1.94 s -> 1.35 s on the EMA weights).
    assert r["post_half_period_s"] < r["pre_half_period_s"] - 0.2, r
    assert df.status.iloc[-1] == "SUCCESS"


@needs_weights
def test_headless_video_strip_and_reset(tmp_path):
    c = cfg(task="pick_and_place", model="cvae_lstm_proposed", keys="0.5:z2=right; 1.0:reset; 1.2:pause",
            duration=1.6, video=tmp_path / "s.mp4", strip=tmp_path / "s.png")
    session, rows, _ = steer.run_headless(c)
    assert (tmp_path / "s.mp4").stat().st_size > 1000 and (tmp_path / "s.png").exists()
    assert (tmp_path / "s.csv").exists()  # the CSV goes next to the video
    # reset: the scene starts again, z_cmd is kept; pause: the arm stops, the clock runs on.
    assert rows[24]["t_s"] > 0.9 and rows[25]["t_s"] < 0.1 and rows[-1]["z2"] != 0
    assert rows[-1]["paused"] and rows[-1]["t_s"] == rows[-3]["t_s"]


@needs_weights
def test_a_video_needs_no_gl_setting(tmp_path):
    """With MUJOCO_GL unset, --video used to die in mujoco's "no OpenGL platform library": main set
    the default after mujoco had been imported."""
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "steer.py"), f"--run-dir={RUN_DIR}",
                           "--duration", "0.4", "--video", str(tmp_path / "v.mp4")],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "v.mp4").stat().st_size > 1000


@pytest.mark.parametrize("flag, value, words", [("--seed", "-3", "--seed must be >= 0, got -3"),
                                                ("--duration", "-1", "--duration must be >= 0"),
                                                ("--z0", "0 nan 0", "--z0 must lie within +-3"),
                                                ("--z0", "0 0 4", "--z0 must lie within +-3")])
def test_bad_numbers_are_refused(flag, value, words):
    with pytest.raises(StageError, match=words.replace("+", r"\+")):
        steer.parse_args([flag, *value.split()])


@needs_weights
@pytest.mark.skipif(not have_x_tools(), reason=NO_X_TOOLS)
def test_live_window_under_xvfb(tmp_path):
    csv = tmp_path / "live.csv"
    with xvfb() as env:
        argv = [str(ROOT / "scripts" / "steer.py"), "--task", "wiping", "--model", "cvae_lstm_proposed",
                f"--run-dir={RUN_DIR}", "--duration", "5", "--csv", str(csv), "--plain-render"]
        with viewer_client(argv, env, settle_s=2.0) as proc:
            press(env, "9", pause_s=1.5)  # z1 (selected) -> strong
            shot = screen(env)
            exited_cleanly(proc)
    saved_screenshot(shot, tmp_path / "screenshot.png")
    df = pd.read_csv(csv)
    assert df.z1.iloc[0] == 0 and df.z1.iloc[-1] == -2  # strong, mirrored (orientation -1)


def test_steer_axes_table_on_a_hand_built_run(tmp_path):
    """scripts/steer_axes.py: rho over the axis's own successful grid rows, medians at the ends,
    and a collapsed latent marked as not steering."""
    import json
    sa = load_script(ROOT / "scripts" / "steer_axes.py", "steer_axes")
    rows = []
    for z, tau, t3, ok in ((-2, -2.0, 12.0, True), (-1, -1.5, 12.0, True), (0, -1.2, 12.0, True),
                           (1, -1.0, 12.0, True), (2, -0.8, 12.0, True), (2, -9.0, 12.0, False)):
        rows.append(dict(kind="grid", axis=1, z1=z, z2=0, success=ok, feature_physical=tau,
                         feature_temporal=t3))
    rows.append(dict(kind="starts", axis=0, z1=0, z2=0, success=True, feature_physical=5.0,
                     feature_temporal=1.0))
    folder = tmp_path / "rollouts" / "wiping" / "cvae_lstm_proposed"
    folder.mkdir(parents=True)
    pd.DataFrame(rows).to_csv(folder / "rollouts.csv", index=False)
    ck = tmp_path / "checkpoints" / "wiping" / "cvae_lstm_proposed"
    ck.mkdir(parents=True)
    per_dim = {"z1": {"kl": 1.0, "spearman": {"physical": -0.8, "temporal": 0.0}},
               "z2": {"kl": 1e-6, "spearman": {"physical": 0.0, "temporal": 0.9}},
               "z3": {"kl": 1e-6, "spearman": {"physical": 0.0, "temporal": 0.0}}}
    (ck / "latents.json").write_text(json.dumps({"per_dim": per_dim}))
    z1, z2 = sa.axis_rows(tmp_path, "wiping", "cvae_lstm_proposed")
    assert (z1["n"], z1["feature_at_minus2"], z1["feature_at_plus2"]) == (5, -2.0, -0.8)
    assert z1["spearman"] == pytest.approx(1.0)
    assert z1["orientation"] == -1 and z2["orientation"] == "undetermined" and z2["n"] == 0
    assert "does not steer" in sa.markdown(pd.DataFrame([z1, z2])).splitlines()[-3]
