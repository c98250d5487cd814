"""The rollouts do not depend on the CPU's kernels (paper.CHOICES["eval_numerics"]): the committed
ACT weights, rolled out closed loop under two of torch's CPU kernel sets (ATEN_CPU_CAPABILITY
"default", scalar, and "avx2", vectorised: another CPU in miniature), give the same commands and
states bit for bit, while their float32 decoder outputs differ in the last bits."""

from __future__ import annotations

import os
import platform
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from common.evaluate import rollout

ROOT = Path(__file__).resolve().parent.parent.parent
WEIGHTS = ROOT / "results" / "cpu" / "checkpoints" / "pick_and_place" / "act" / "weights.pt"

# One process per kernel set (the capability is read when torch loads): 4 development starts for
# 4 s of closed loop, then the float32 decoder on fixed inputs; prints the digests.
SCRIPT = f"""
import hashlib, sys
import numpy as np, torch
sys.path.insert(0, {str(ROOT)!r})
torch.set_num_threads(1)
from common.evaluate import rollout
from common.learn import models
policy = models.load_policy({str(WEIGHTS)!r})
specs = rollout.starts_specs(rollout.START_SPLITS["dev"], n=4)
res = rollout.run_batch("pick_and_place", policy, specs, horizon_s=4.0)
h = hashlib.sha256()
for r in res:
    for key in ("command", "state"):
        h.update(np.ascontiguousarray(r["episode"][key]).tobytes())
rng = np.random.default_rng(0)
S = policy.mean.numpy() + policy.std.numpy() * rng.standard_normal((8, 24))
Z = rng.standard_normal((8, 3))
f32 = models.load_policy({str(WEIGHTS)!r}, dtype=torch.float32).predict(S, Z)
print(h.hexdigest(), hashlib.sha256(f32.tobytes()).hexdigest())
"""


def digests(capability: str) -> tuple[str, str]:
    env = dict(os.environ, ATEN_CPU_CAPABILITY=capability, OMP_NUM_THREADS="1")
    out = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    loop, f32 = out.stdout.split()
    return loop, f32


@pytest.mark.skipif(platform.machine().lower() not in ("x86_64", "amd64"),
                    reason="ATEN_CPU_CAPABILITY's avx2 kernels exist on x86-64 only")
def test_closed_loop_is_the_same_under_two_kernel_sets():
    if not WEIGHTS.exists():
        pytest.skip(f"{WEIGHTS} is not committed here")
    scalar, vector = digests("default"), digests("avx2")
    assert scalar[1] != vector[1], "float32 outputs agree: the two kernel sets were not different"
    assert scalar[0] == vector[0]


def test_commands_are_rounded_to_the_quantum():
    q = rollout.COMMAND_QUANTUM
    cmd = np.array([0.123456789, -2.4e-6, 7.6e-6, -0.3333333333, np.nan, np.inf])
    out = rollout.quantize_command(cmd)
    np.testing.assert_allclose(out[:4], [0.12346, 0.0, q, -0.33333], rtol=0, atol=1e-15)
    assert np.isnan(out[4]) and out[5] == np.inf
    # a perturbation far below the quantum lands on the same grid point (the point of the grid)
    assert (rollout.quantize_command(cmd[:4] * (1 + 1e-14)) == out[:4]).all()
