"""Steer a learned policy live: change the directive (z_cmd) while the arm moves.

The policy runs closed loop exactly as in 04_rollout.py (common/evaluate/rollout.py Lockstep: one policy
call per 40 ms, eq. (WAC) with 1/log(i+1), the 2 ms position/force controller), for one env, with
z_cmd set by a person. Live, the MuJoCo passive viewer shows the follower scene in real time and
takes keys; headless (--keys and/or --video), a timed key script drives the same loop and the run
is written as a captioned MP4 and a CSV (time, z_cmd, features). Both paths hand their keys to the
same Session.tick, so the headless test exercises the live path's logic.

Keys (live)                         Key script (--keys "2.0:z1=strong; 8.0:z2=fast")
  Left / Right  choose latent          zK=LEVEL   a level name of zK's directive (weak/moderate/
  7 / 8 / 9     low / moderate / high             strong, slow/moderate/fast, left/center/right)
                level of that latent              or a number (raw z)
  Up / Down     nudge z by +-0.5       zK+ / zK-  nudge zK by +-0.5
  Home          reset the scene        select=K, level=low|mid|high, up, down, reset, pause
  Space         pause / resume

A level maps to z through the paper's x = (z + 2) / 4 (x = 0, 0.5, 1 for the three levels), with
the sign of the model's orientation (latents.json, common/evaluate/results.py read_orientation): where the
latent's Spearman with its directive is negative, "strong" is z = -2. A latent whose orientation
is undetermined (collapsed: KL per dim or |Spearman| below the bar) says so in the overlay and does
not steer: its z stays where it is.

Usage:  .venv/bin/python scripts/steer.py --task wiping --model cvae_lstm_proposed
        MUJOCO_GL=egl .venv/bin/python scripts/steer.py --task wiping --model cvae_lstm_proposed \\
            --keys "0:z2=slow; 8:z2=fast" --duration 18 --video steer.mp4 --csv steer.csv
"""

from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

# A headless run renders offscreen: mujoco picks its GL backend once, when first imported (through
# common.sim below), so the default must be set here, not in main. The live viewer keeps GLFW.
if any(a in ("--headless", "--keys", "--video") or a.startswith(("--keys=", "--video="))
       for a in sys.argv[1:]):
    os.environ.setdefault("MUJOCO_GL", "egl")

from common import cli, paper  # noqa: E402
from common.live import due as due_actions, parse_keys, run_viewer  # noqa: E402
from common.sim import tasks  # noqa: E402
from common.io import StageError, check_at_least, check_choice, run_stage, write_csv  # noqa: E402
from common.evaluate.results import UNDETERMINED, latent_kl, read_orientation  # noqa: E402
from common.evaluate.rollout import FINGER_MODES, Lockstep, RolloutSpec  # noqa: E402

DT = paper.LEARNING_PERIOD_S
NUDGE = 0.5  # the step
# Choices (paper.CHOICES["steer"]): the z range a person can command, the window of the live
# wiping feature, and how often the live features are recomputed.
Z_LIMIT = 3.0
FEATURE_WINDOW_S = 6.0
FEATURE_EVERY = 12  # learning steps (0.48 s)
LEVEL_X = {"low": 0.0, "mid": 0.5, "high": 1.0}
# GLFW key codes of the live keys -> the key-script action they stand for. Digits 0-5 and most
# letters toggle the viewer's own geom groups and rendering flags, so the keys avoid them.
KEYMAP = {263: "select=prev", 262: "select=next", 55: "level=low", 56: "level=mid",
          57: "level=high", 265: "up", 264: "down", 268: "reset", 32: "pause"}
# What tasks.check says of an episode still under way (not yet a failure).
PENDING = {"eraser not grasped": "reaching", "block missed": "reaching",
           "three wiping cycles not finished within the horizon": "wiping",
           "gripper did not open (stopped)": "carrying"}


@dataclass
class Config:
    task: str = "wiping"
    """wiping | pick_and_place"""
    model: str = "cvae_lstm_proposed"
    """act | act_proposed | cvae_lstm | cvae_lstm_proposed"""
    run_dir: Path | None = None
    """run directory with checkpoints/<task>/<model>/{weights.pt,latents.json}; default results/cpu"""
    seed: int = 10100
    """initial conditions (start pose, object offset) as a rollout with this seed draws them; the
    default is the first online-switch trial of 04_rollout (it grasps with CVAE-LSTM (Proposed))"""
    z0: tuple[float, ...] = (0.0, 0.0, 0.0)
    """z_cmd at the start"""
    weighting: str = paper.DEFAULT_WEIGHTING
    """eq. (WAC) weighting: none | inv | exp | invlog"""
    finger: str = "model"
    """model | latch (common/evaluate/rollout.py FINGER_MODES)"""
    keys: str = ""
    """headless key script, 'TIME:ACTION; ...' (seconds from the start), e.g. '2.0:z1=strong; 8.0:z2=fast'"""
    video: Path | None = None
    """headless: write the run as a captioned MP4 here"""
    csv: Path | None = None
    """write time, z_cmd and the live features per 40 ms here (default: next to --video)"""
    strip: Path | None = None
    """headless: also write a PNG strip of frames here"""
    duration: float = 0.0
    """seconds to run (0: headless until 8 s after the last scripted key; live until the window closes)"""
    headless: bool = False
    """run without a window (implied by --keys or --video)"""
    plain_render: bool = False
    """live: draw without shadows, reflections and skybox (for software GL, e.g. under Xvfb,
    which is slower than real time with them)"""
    warnings: list = field(default_factory=list, metadata={"cli": False})

    def __post_init__(self):
        check_choice("task", self.task, paper.TASKS)
        check_choice("model", self.model, paper.MODELS)
        check_choice("weighting", self.weighting, paper.WEIGHTINGS)
        check_choice("finger", self.finger, FINGER_MODES)
        if len(self.z0) != paper.LATENT_DIM:
            raise StageError(f"--z0 takes {paper.LATENT_DIM} numbers, got {len(self.z0)}")
        if not all(math.isfinite(v) and abs(v) <= Z_LIMIT for v in self.z0):
            raise StageError(f"--z0 must lie within +-{Z_LIMIT:g} (the keys' range), got "
                             f"{' '.join(f'{v:g}' for v in self.z0)}")
        check_at_least(self, 0, "seed", "duration")
        self.run_dir = cli.as_path(self.run_dir, Path("results/cpu"))
        self.headless = self.headless or bool(self.keys) or self.video is not None
        if self.csv is None and self.video is not None:
            self.csv = Path(self.video).with_suffix(".csv")


@dataclass
class Axis:
    """A latent coordinate as the person sees it: its directive, orientation sign, KL."""
    k: int  # 1..3
    directive: str | None  # None: not tied to a directive (z3, the unconstrained latent)
    sign: int  # +1 / -1, or UNDETERMINED (0): does not steer
    kl: float

    @property
    def steers(self) -> bool:
        return self.directive is not None and self.sign != UNDETERMINED

    def z_of(self, x: float) -> float:
        """z for directive level x (x = (z + 2) / 4 in the model's orientation)."""
        return self.sign * (4.0 * x - 2.0)

    def level_text(self, z: float) -> str:
        if self.directive is None:
            return "unconstrained"
        if not self.steers:
            return f"collapsed (KL {self.kl:.1e} nats): does not steer"
        x = (self.sign * z + 2.0) / 4.0
        names = paper.LEVEL_NAMES[self.directive]
        if x < -0.05:
            name = f"beyond {names[0]}"
        elif x > 1.05:
            name = f"beyond {names[2]}"
        else:
            i = int(np.argmin([abs(x - v) for v in paper.WEAK_LABEL_LEVELS]))
            name = ("" if abs(x - paper.WEAK_LABEL_LEVELS[i]) < 0.05 else "~") + names[i]
        return f"{self.directive} {name} (x={x:.2f})"


def model_axes(run_dir: Path, task: str, model: str) -> list[Axis]:
    """z1, z2 <-> the task's directives (paper.DIRECTIVES), z3 unconstrained; orientation and
    collapse from the committed latents.json (read_orientation, the tables' rule)."""
    orient = read_orientation(None, run_dir, task, model)
    kl = latent_kl(run_dir, task, model)
    out = []
    for k in paper.LATENT_AXES:
        d = paper.DIRECTIVES[task][k - 1] if k <= paper.N_CONSTRAINED else None
        out.append(Axis(k, d, orient[(k, d)] if d else UNDETERMINED, kl.get(f"z{k}", math.nan)))
    return out


class Session:
    """One steered rollout: the loop (rollout.Lockstep, one env), z_cmd and the person's keys."""

    def __init__(self, task: str, policy, axes: list[Axis], seed: int, z0=(0.0, 0.0, 0.0),
                 weighting: str = paper.DEFAULT_WEIGHTING, finger: str = "model"):
        self.task, self.axes = task, axes
        spec = RolloutSpec("steer", "steer", 0, tuple(z0), weighting, seed)
        self.loop = Lockstep(task, policy, [spec], finger=finger, end_when_over=False)
        self.sim = self.loop.sims[0]
        self.z = np.asarray(z0, float).copy()
        steering = [a.k for a in axes if a.steers]
        self.selected = steering[0] if steering else 1
        self.paused = False
        self.clock = 0.0  # session time (s): runs on while paused and across resets
        self.message = ""
        self.feats: dict = {}
        self._ticks = 0

    # ---- keys -----------------------------------------------------------------------------------
    def apply(self, action: str) -> None:
        """Apply one action (a key-script action; live keys map to the same, KEYMAP)."""
        a = action.replace(" ", "")
        if a == "pause":
            self.paused = not self.paused
            self.message = "paused" if self.paused else "resumed"
        elif a == "reset":
            self.loop.reset()
            self.feats = {}
            self.message = "reset"
        elif a.startswith("select="):
            v = a[7:]
            if v in ("next", "prev"):
                self.selected = (self.selected - 1 + (1 if v == "next" else -1)) % len(self.axes) + 1
            else:
                self.selected = self._axis(v.lstrip("z")).k
            self.message = f"z{self.selected} selected"
        elif a.startswith("level="):
            if a[6:] not in LEVEL_X:
                raise StageError(f"bad level in {action!r}: low, mid or high")
            self._set(self.axes[self.selected - 1], x=LEVEL_X[a[6:]])
        elif a in ("up", "down"):
            self._set(self.axes[self.selected - 1], dz=NUDGE if a == "up" else -NUDGE)
        elif a.startswith("z") and a[-1:] in "+-" and "=" not in a:
            axis = self._axis(a[1:-1])
            self.selected = axis.k
            self._set(axis, dz=NUDGE if a[-1] == "+" else -NUDGE)
        elif a.startswith("z") and "=" in a:
            k, _, v = a[1:].partition("=")
            axis = self._axis(k)
            self.selected = axis.k
            names = paper.LEVEL_NAMES.get(axis.directive or "", ())
            if v in names:
                self._set(axis, x=paper.WEAK_LABEL_LEVELS[names.index(v)])
            else:
                try:
                    self._set(axis, z=float(v))
                except ValueError:
                    raise StageError(f"bad value in {action!r}: a number or one of "
                                     f"{', '.join(names) or '(z3 has no levels)'}") from None
        else:
            raise StageError(f"unknown action {action!r}")

    def _axis(self, k: str) -> Axis:
        if k not in ("1", "2", "3"):
            raise StageError(f"no latent z{k}: z1, z2 or z3")
        return self.axes[int(k) - 1]

    def _set(self, axis: Axis, x: float | None = None, dz: float = 0.0, z: float | None = None):
        if not axis.steers:
            self.message = f"z{axis.k} {axis.level_text(0.0)}"
            return
        new = axis.z_of(x) if x is not None else (z if z is not None else self.z[axis.k - 1] + dz)
        self.z[axis.k - 1] = float(np.clip(new, -Z_LIMIT, Z_LIMIT))
        self.message = f"z{axis.k} = {self.z[axis.k - 1]:+.1f}: {axis.level_text(self.z[axis.k - 1])}"

    # ---- the loop -------------------------------------------------------------------------------
    def tick(self, actions=()) -> dict:
        """Apply the actions, then one learning step (40 ms) unless paused; the CSV row."""
        for a in actions:
            self.apply(a)
        if not self.paused:
            self.loop.step(z=self.z[None])
        if self._ticks % FEATURE_EVERY == 0:
            self.feats = self.live_features()
        self._ticks += 1
        self.clock += DT
        return self.row()

    @property
    def env(self):
        return self.loop.envs[0]

    def episode(self) -> dict:
        ep = self.env.rec.arrays()
        ep["unstable"] = self.env.unstable
        return ep

    def live_features(self) -> dict:
        """The live feature (wiping: half-period and tau4 minimum over the last FEATURE_WINDOW_S;
        pick-and-place: the base joint's bearing q1 + pi now and at the placing) and success."""
        e, t = self.env, self.loop.t
        ep = self.episode()
        out = {"half_period_s": np.nan, "tau4_min_Nm": np.nan, "half_cycles": 0,
               "bearing_rad": np.nan, "placed_bearing_rad": np.nan}
        if len(ep["time_s"]) < 2:
            return dict(out, status="starting")
        if self.task == "wiping":
            if e.grasp_t is not None:
                r = tasks.switch_response(ep, t_switch=t, t_from=max(e.grasp_t, t - FEATURE_WINDOW_S))
                out["half_period_s"], out["tau4_min_Nm"] = r["pre_half_period_s"], r["pre_tau4_min"]
                phase = tasks.wiping_crossings(ep)
                out["half_cycles"] = 0 if phase is None else max(len(phase[2]) - 1, 0)
        else:
            out["bearing_rad"] = float(ep["state"][-1, tasks.Q1] + tasks.SPATIAL_OFFSET_RAD)
            out["placed_bearing_rad"] = tasks.pick_and_place_features(ep)["spatial"]
        reason = tasks.check(self.task, ep)
        if reason == "stopped before three wiping cycles":  # q1 still for tasks.STALL_S
            reason = ("three wiping cycles not finished within the horizon"
                      if e.grasp_t is None or t - e.grasp_t < tasks.STALL_S else "stalled")
        out["status"] = ("SUCCESS" if reason == "" else
                         f"running: {PENDING[reason]}" if reason in PENDING else f"FAILED: {reason}")
        return out

    def row(self) -> dict:
        r = {"clock_s": round(self.clock, 6), "t_s": round(self.loop.t, 6),
             **{f"z{k}": float(self.z[k - 1]) for k in paper.LATENT_AXES},
             "selected": self.selected, "paused": self.paused}
        r.update({k: v for k, v in self.feats.items()})
        return r

    def overlay(self) -> tuple[str, str]:
        """The overlay: z_cmd and its level per latent, the live feature, success (left: names)."""
        left, right = [], []
        for a in self.axes:
            left.append(("> " if a.k == self.selected else "  ") + f"z{a.k}")
            right.append(f"{self.z[a.k - 1]:+.1f}  {a.level_text(self.z[a.k - 1])}")
        f = self.feats
        if self.task == "wiping":
            left += ["half-period", "press tau4 min"]
            right += [_num(f.get("half_period_s"), "s") + f"  ({f.get('half_cycles', 0)} half-cycles)",
                      _num(f.get("tau4_min_Nm"), "N m")]
        else:
            left += ["bearing", "placed at"]
            right += [_num(f.get("bearing_rad"), "rad"), _num(f.get("placed_bearing_rad"), "rad")]
        left += ["task", "t"]
        right += [f.get("status", "starting") + (" [PAUSED]" if self.paused else ""),
                  f"{self.loop.t:.2f} s   {self.message}"]
        return "\n".join(left), "\n".join(right)


def _num(v, unit: str) -> str:
    return "--" if v is None or not np.isfinite(v) else f"{v:.2f} {unit}"


def open_session(cfg: Config) -> Session:
    from common.learn.models import load_policy
    path = cfg.run_dir / "checkpoints" / cfg.task / cfg.model / "weights.pt"
    if not path.exists():
        raise StageError(f"{path} missing (03_train.py writes it)")
    policy = load_policy(path, device="cpu")
    return Session(cfg.task, policy, model_axes(cfg.run_dir, cfg.task, cfg.model), cfg.seed,
                   cfg.z0, cfg.weighting, cfg.finger)


def run_headless(cfg: Config, session: Session | None = None) -> tuple[Session, list[dict], list]:
    """The key script through Session.tick; returns the session, the CSV rows and the frames
    (follower q, object position, overlay lines) per 40 ms. Writes --csv, --video, --strip."""
    session = session or open_session(cfg)
    events = parse_keys(cfg.keys)
    duration = cfg.duration or ((events[-1][0] if events else 0.0) + 8.0)
    due = due_actions(events, DT)
    rows, frames = [], []
    for k in range(int(round(duration / DT))):
        rows.append(session.tick(due.get(k, ())))
        d = session.sim.d
        frames.append((d.qpos[:8].copy(), d.xpos[session.sim.object_body].copy(), session.overlay()))
    if cfg.csv:
        import pandas as pd
        write_csv(Path(cfg.csv), pd.DataFrame(rows))
    if cfg.video or cfg.strip:
        write_pictures(cfg, rows, frames)
    return session, rows, frames


def write_pictures(cfg: Config, rows: list[dict], frames: list) -> None:
    from common.sim import render
    ep = {"time_s": np.array([r["clock_s"] for r in rows]),
          "state": np.array([np.concatenate([q, np.zeros(16)]) for q, _, _ in frames]),
          "object_pos": np.array([o for _, o, _ in frames])}

    def lines(i):
        left, right = frames[i][2]
        return [f"{a.strip('> ').ljust(8)} {b}"[:60] for a, b in zip(left.split("\n"), right.split("\n"))
                if not a.strip().startswith("z") or b.split()[0] != "+0.0" or "> " in a]

    if cfg.video:
        caption = f"steer.py {cfg.task}/{cfg.model}: {cfg.keys}"[:56]
        render.write_video(cfg.task, ep, Path(cfg.video), caption, overlay=lines)
    if cfg.strip:
        idx = np.linspace(0, len(rows) - 1, 5).round().astype(int)
        titles = [f"t={rows[i]['clock_s']:.1f}s  z=(" + ",".join(f"{rows[i][f'z{k}']:+.0f}" for k in (1, 2, 3))
                  + ")\n" + _strip_feature(cfg.task, rows[i]) for i in idx]
        render.render_states(cfg.task, ep, idx, Path(cfg.strip), titles=titles)


def _strip_feature(task: str, r: dict) -> str:
    if task == "wiping":
        return f"half-period {_num(r.get('half_period_s'), 's')}, tau4 min {_num(r.get('tau4_min_Nm'), 'N m')}"
    return f"bearing {_num(r.get('bearing_rad'), 'rad')}"


def run_live(cfg: Config) -> Session:
    """The passive viewer in real time; keys from its thread go through the same Session.tick."""
    from common.sim import render
    session = open_session(cfg)
    rows = []

    def step(actions, viewer) -> bool:
        rows.append(session.tick(actions))
        if cfg.csv and len(rows) % 25 == 0:
            _write_rows(cfg.csv, rows)
        return not (cfg.duration and session.clock >= cfg.duration)

    run_viewer(session.sim.m, session.sim.d, KEYMAP, step, session.overlay, DT, render.CAMERA,
               plain=cfg.plain_render)
    if cfg.csv:
        _write_rows(cfg.csv, rows)
    return session


def _write_rows(path: Path, rows: list[dict]) -> None:
    import pandas as pd
    write_csv(Path(path), pd.DataFrame(rows))


def main(cfg: Config) -> None:
    if cfg.headless:
        session, rows, _ = run_headless(cfg)
        last = rows[-1]
        print(f"steer.py {cfg.task}/{cfg.model}: {len(rows)} steps, z_cmd "
              f"({last['z1']:+.1f}, {last['z2']:+.1f}, {last['z3']:+.1f}), {last.get('status', '')}"
              + (f" -> {cfg.csv}" if cfg.csv else "") + (f", {cfg.video}" if cfg.video else ""))
    else:
        if os.environ.get("MUJOCO_GL", "glfw") != "glfw":
            raise StageError("the live viewer needs MUJOCO_GL=glfw (or unset) and a display; "
                             "use --keys/--video to run headless")
        run_live(cfg)


def parse_args(argv=None) -> Config:
    return cli.parse(Config, argv, __doc__.split("\n")[0],
                     choices={"task": paper.TASKS, "model": paper.MODELS,
                              "weighting": paper.WEIGHTINGS, "finger": FINGER_MODES})


if __name__ == "__main__":
    run_stage(lambda: main(parse_args()))
