"""scripts/host_kernels.py: the comparison of two collections and of two rollout records, the
child-process probe, and the committed table's markdown (the measurement itself depends on the
host and is not repeated)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from common.io import StageError, load_script

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def mod():
    return load_script(ROOT / "scripts" / "host_kernels.py", "host_kernels")


def _collection(root: Path, state: np.ndarray, feature: float, success: bool = True) -> Path:
    for rel in ("demos/episode_0000.npz", "demos/episode_0001.npz", "reference/physical/episode_0000.npz"):
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        np.savez(root / rel, state=state if rel.endswith("0001.npz") else np.zeros((4, 3), np.float32),
                 success=np.bool_(success or not rel.endswith("0001.npz")))
    pd.DataFrame(dict(directive=["physical", "physical"], level=[0.0, 0.0], trial=[0, 1],
                      success=[True, True], failure_reason=[np.nan, np.nan],
                      feature=[1.0, feature])).to_csv(root / "reference" / "features.csv", index=False)
    return root


def test_two_collections_are_compared_file_by_file(mod, tmp_path):
    base = np.zeros((4, 3), np.float32)
    a = _collection(tmp_path / "a", base, 2.0)
    same = mod.compare_collections(a, _collection(tmp_path / "b", base, 2.0))
    assert same == dict(n=3, n_differ=0, max_abs_diff=0.0, failed=0, ref_n=2, ref_differ=0)
    moved = base.copy()
    moved[2, 1] = np.float32(0.25)
    other = mod.compare_collections(a, _collection(tmp_path / "c", moved, 2.0 + 1e-12))
    assert other == dict(n=3, n_differ=1, max_abs_diff=0.25, failed=0, ref_n=2, ref_differ=1)
    failing = mod.compare_collections(a, _collection(tmp_path / "d", base, 2.0, success=False))
    assert failing["failed"] == 1 and failing["n_differ"] == 1 and failing["max_abs_diff"] == 0.0
    (tmp_path / "c" / "demos" / "episode_0000.npz").unlink()
    with pytest.raises(StageError, match="missing"):
        mod.compare_collections(a, tmp_path / "c")
    with pytest.raises(StageError, match="no episodes"):
        mod.compare_collections(tmp_path / "empty", a)


def test_tracking_statistics_are_compared_number_by_number(mod, tmp_path):
    (tmp_path / "a.json").write_text('{"x": 0.1, "y": 2.0}')
    (tmp_path / "b.json").write_text('{"x": 0.1, "y": 2.0000000001}')
    assert mod.tracking_differ(tmp_path / "a.json", tmp_path / "b.json") == (2, 1)
    (tmp_path / "c.json").write_text('{"x": 0.1}')
    with pytest.raises(StageError, match="same statistics"):
        mod.tracking_differ(tmp_path / "a.json", tmp_path / "c.json")


def _rollouts(path: Path, feature: float = 1.5, success: bool = True, trials=(0, 1, 2)) -> Path:
    rows = [dict(task="wiping", model="act", kind="starts", trial=i, seed=10 + i, success=success or i != 1,
                 failure_reason=np.nan if success or i != 1 else "eraser not grasped",
                 feature_temporal=feature if i == 1 else 12.0, grasp_jaw_mm=np.nan, trace=f"traces/start_{i}.npz")
            for i in trials]
    rows.append(dict(rows[0], kind="grid"))  # another kind's row, not compared
    pd.DataFrame(rows).to_csv(path, index=False)
    return path


def test_two_rollout_records_are_compared_start_by_start(mod, tmp_path):
    a = _rollouts(tmp_path / "a.csv")
    assert mod.compare_rollouts(a, _rollouts(tmp_path / "b.csv")) == dict(
        n=3, n_differ=0, max_abs_diff=0.0, outcomes_differ=0)
    moved = mod.compare_rollouts(a, _rollouts(tmp_path / "c.csv", feature=1.5 + 2 ** -20))
    assert moved == dict(n=3, n_differ=1, max_abs_diff=2 ** -20, outcomes_differ=0)
    flipped = mod.compare_rollouts(a, _rollouts(tmp_path / "d.csv", success=False))
    assert flipped["outcomes_differ"] == 1 and flipped["n_differ"] == 1
    # the committed 50 against this host's first starts: only the starts both hold
    assert mod.compare_rollouts(a, _rollouts(tmp_path / "e.csv", trials=(0, 1)))["n"] == 2
    with pytest.raises(StageError, match="same starts"):
        mod.compare_rollouts(a, _rollouts(tmp_path / "f.csv", trials=(5,)))


def test_the_probe_in_a_child_under_the_default_kernels_equals_the_probe_here(mod):
    here = mod.probe()
    assert mod.run_probe({}) == here
    assert set(here) == set(mod.FUNCTIONS)


def test_the_settings_name_only_kernels_this_host_has(mod):
    sets = mod.settings()
    assert sets["default"] == {}
    found = mod.numpy_dispatch()
    assert ("numpy_baseline" in sets) == bool(found)
    if found:
        assert sets["numpy_baseline"]["NPY_DISABLE_CPU_FEATURES"].split() == found


def test_the_glibc_mask_reaches_libm_where_the_cpu_has_fma(mod):
    """numpy's float64 exp has no vector kernel of its own below AVX-512: it calls glibc's libm,
    whose FMA variant the mask turns off (on a CPU with FMA; without it the mask changes nothing)."""
    sets = mod.settings()
    if "glibc_baseline" not in sets:
        pytest.skip("not glibc >= 2.33 on x86-64")
    cpuinfo = Path("/proc/cpuinfo")
    if not cpuinfo.exists() or " fma" not in cpuinfo.read_text():
        pytest.skip("no FMA: glibc runs its SSE2 libm already")
    masked, here = mod.run_probe(sets["glibc_baseline"]), mod.probe()
    if "AVX512F" in mod.numpy_dispatch():
        pytest.skip("numpy's own AVX-512 exp runs here, not libm's")
    assert masked["exp"] != here["exp"] and masked["tanh"] == here["tanh"]  # tanh: numpy's own kernel


def test_the_committed_markdown_is_the_committed_csv(mod):
    csv = ROOT / "results" / "cpu" / "tables" / "host_kernels.csv"
    df = pd.read_csv(csv)
    assert list(df.columns) == mod.COLUMNS and df["host"].nunique() == 1
    assert (df["same"] == (df["n_differ"] == 0)).all() and (df["n_differ"] <= df["n"]).all()
    assert mod.markdown(df) == (csv.with_suffix(".md")).read_text()


def test_check_passes_only_where_every_committed_number_is_the_same(mod, monkeypatch, capsys):
    def frame(n_differ):
        return pd.DataFrame([dict(kind="collection", task="wiping", what="tracking", setting="committed",
                                  same=n_differ == 0, n=6, n_differ=n_differ, max_abs_diff=np.nan,
                                  failed=np.nan, outcomes_differ=np.nan, where="", host="a CPU"),
                             dict(kind="rollout", task="wiping", what="starts", setting="committed",
                                  same=True, n=10, n_differ=0, max_abs_diff=0.0, failed=np.nan,
                                  outcomes_differ=0, where="", host="a CPU")])
    monkeypatch.setattr(mod, "measure", lambda jobs, sets: frame(0))
    assert mod.check(1) == 0 and "collects and rolls out the committed bits" in capsys.readouterr().out
    monkeypatch.setattr(mod, "measure", lambda jobs, sets: frame(2))
    out = mod.check(1), capsys.readouterr().out
    assert out[0] == 1 and "2 of 6 differ" in out[1] and "0 outcome(s)" in out[1]
    assert "(0 of 10 rollout outcomes differ)" in out[1]
    monkeypatch.setattr(mod, "measure", lambda jobs, sets: frame(0).iloc[:0])
    with pytest.raises(StageError, match="no committed collection or rollouts"):
        mod.check(1)


def test_the_machine_string_names_the_array_kernels():
    from common.io import array_kernels, machine, numpy_dispatch
    kernels = array_kernels()
    assert machine().endswith("; " + kernels) and kernels.startswith(f"numpy {np.__version__} (")
    assert (numpy_dispatch()[-1] if numpy_dispatch() else "baseline") in kernels
    import platform
    if platform.libc_ver()[0] == "glibc":  # glibc's libm picks FMA code at load time too
        assert f"; glibc {platform.libc_ver()[1]} (" in kernels
