"""scripts/levers.py: the overview of every lever tried on the seed spread re-reads the studies'
tables faithfully (ranges, the criterion, the pooled TSR), refuses sources that disagree on the
same trainings, names the sources it did not find, and equals the committed table."""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
from common.evaluate import metrics  # noqa: E402
from common.io import StageError, load_script  # noqa: E402


def _load():
    return load_script(ROOT / "scripts" / "levers.py", "levers")


def _arms(tmp: Path, ema_act=(42, 40, 31)) -> None:
    rows = [dict(task="pick_and_place", model="act", seed=s, arm=arm, step=3200, budget=3200, n=50,
                 successes=v, tsr=2.0 * v, failures="")
            for arm, vals in (("last", (34, 3, 24)), ("ema", ema_act)) for s, v in enumerate(vals)]
    rows.append(dict(task="pick_and_place", model="act", seed=0, arm="ema", step=1600, budget=3200, n=50,
                     successes=0, tsr=0.0, failures=""))  # a checkpoint of the spread, not the budget's end
    rows.append(dict(task="wiping", model="act", seed=0, arm="ema", step=3200, budget=3200, n=50,
                     successes=50, tsr=100.0, failures=""))  # another task: not a pick-and-place row
    (tmp / "tables").mkdir(parents=True, exist_ok=True)
    pd.DataFrame(rows).to_csv(tmp / "tables" / "weights_arms.csv", index=False)


def _demos(tmp: Path, person_act=(42, 40, 31)) -> None:
    rows = [dict(case=case, task="pick_and_place", model=m, seed=s, successes=v, n=50, failures="",
                 tsr=0.0, lo=0.0, hi=0.0)
            for case, m, vals in (("person", "act", person_act), ("person", "act_proposed", (15, 15, 20)),
                                  ("base", "act", (15, 0, 6)), ("person_batch256", "act", (36, 39)))
            for s, v in enumerate(vals)]
    pd.DataFrame(rows).to_csv(tmp / "tables" / "demos_seeds.csv", index=False)


def test_rows_ranges_and_the_criterion(tmp_path):
    lv = _load()
    _arms(tmp_path)
    _demos(tmp_path)
    df, missing = lv.lever_rows(tmp_path)
    assert "budget_arms.csv" in missing and "weights_arms.csv" not in missing
    key = {(r.setting, r.model): r for r in df.itertuples()}
    last = key[(lv.WEIGHTS_ARMS["last"], "act")]
    assert last.successes == "34 3 24" and last.range_pts == pytest.approx(62.0) and not last.within_criterion
    assert last.pooled_tsr == pytest.approx(2 * (34 + 3 + 24) / 3)
    ema = key[(lv.WEIGHTS_ARMS["ema"], "act")]
    assert ema.successes == "42 40 31" and ema.range_pts == pytest.approx(22.0) and not ema.within_criterion
    assert key[(lv.DEMOS_CASES["person_batch256"], "act")].within_criterion  # 36 / 39: 6 points
    # the committed setting is the EMA arm's trainings for ACT: shown once; ACT (Proposed) keeps its row
    assert (lv.DEMOS_CASES["person"], "act") not in key and (lv.DEMOS_CASES["person"], "act_proposed") in key
    assert set(df["starts"]) == {"development"}
    text = lv.markdown(df, missing)
    assert "budget_arms.csv" in text.split("Sources not found:")[1] and "34 / 3 / 24" in text


def test_six_seeds_join_a_setting_at_seeds_0_2_with_its_fresh_seeds(tmp_path):
    """A setting of the demos study trained again at the fresh seeds 3-5 (noise_confirm.csv) gets
    one more row over all its trainings, in seed order, with the share of 3 within the criterion."""
    lv = _load()
    _arms(tmp_path)
    _demos(tmp_path)
    rows = [dict(case=c, task="pick_and_place", model="act", seed=s, successes=v, n=50, failures="", val_rec=0.5)
            for c, vals in (("batch256", (42, 27, 42)), ("lr1e4", (9, 1, 1))) for s, v in zip((3, 4, 5), vals)]
    pd.DataFrame(rows).to_csv(tmp_path / "tables" / "noise_confirm.csv", index=False)
    df, _ = lv.lever_rows(tmp_path)
    six = df[df["lever"] == "six_batch256"]
    assert len(six) == 1 and six.iloc[0]["successes"] == "36 39 42 27 42"  # seeds 0, 1, then 3-5
    assert six.iloc[0]["trainings"] == "s0 s1 s3 s4 s5" and six.iloc[0]["range_pts"] == pytest.approx(30.0)
    assert six.iloc[0]["share_within"] == pytest.approx(
        metrics.chance_within([72.0, 78.0, 84.0, 54.0, 84.0], lv.CRITERION))
    lr = df[df["lever"] == "noise_lr1e4"].iloc[0]
    assert lr["within_criterion"] and lr["pooled_tsr"] == pytest.approx(2 * 11 / 3)  # narrow at the floor
    assert "six_lr1e4" not in set(df["lever"]) and "six_committed" not in set(df["lever"])  # no such pair


def test_six_float64_seeds_join_the_committed_weights_with_b1_here(tmp_path):
    """Each model's committed weights on the development starts (seed_spread.csv's dev columns)
    and the committed setting retrained here at seeds 3-5 (noise_confirm.csv's b1_here) make one
    row over six trainings; a model without dev records, or whose starts differ, gets none or fails."""
    lv = _load()
    _arms(tmp_path)
    t = tmp_path / "tables"
    spread = [dict(task="pick_and_place", model="act", seeds="0 1 2", successes="36 34 13", n_starts=50,
                   dev_successes="44 42 31", dev_n_starts=50),
              dict(task="pick_and_place", model="cvae_lstm", seeds="0 1 2", successes="7 9 2", n_starts=50,
                   dev_successes=float("nan"), dev_n_starts=float("nan")),  # no development-start records
              dict(task="wiping", model="act", seeds="0 1 2", successes="50 50 50", n_starts=50,
                   dev_successes="1 1 1", dev_n_starts=50)]  # wiping: its own six, nothing else
    pd.DataFrame(spread).to_csv(t / "seed_spread.csv", index=False)
    here = [dict(case="b1_here", task=task, model=m, seed=s, successes=v, n=50, failures="", val_rec=0.5)
            for task, m, vals in (("pick_and_place", "act", (45, 17, 23)), ("pick_and_place", "cvae_lstm", (10, 11, 12)),
                                  ("wiping", "act", (40, 41, 42)))
            for s, v in zip((3, 4, 5), vals)]
    pd.DataFrame(here).to_csv(t / "noise_confirm.csv", index=False)
    df, _ = lv.lever_rows(tmp_path)
    six = df[df["lever"] == lv.SIX_F64[0]]
    assert list(six["model"]) == ["act"] and list(six["task"]) == ["pick_and_place"]
    wiping = df[df["task"] == "wiping"]  # the one wiping row: its six, under a key of its own
    assert list(wiping["lever"]) == [f"{lv.SIX_F64[0]}_wiping"] and wiping.iloc[0]["successes"] == "1 1 1 40 41 42"
    assert wiping.iloc[0]["setting"].startswith("wiping: ") and "on wiping each model's six" in lv.markdown(df, [])
    assert df[(df["lever"] == "noise_b1_here") & (df["model"] == "act")].iloc[0]["successes"] == "45 17 23"
    row = six.iloc[0]
    assert row["trainings"] == "s0 s1 s2 s3 s4 s5" and row["successes"] == "44 42 31 45 17 23"
    assert row["range_pts"] == pytest.approx(56.0) and not row["within_criterion"]
    assert row["pooled_tsr"] == pytest.approx(2 * (44 + 42 + 31 + 45 + 17 + 23) / 6)
    tsrs = [88.0, 84.0, 62.0, 90.0, 34.0, 46.0]
    assert row["share_within"] == pytest.approx(metrics.chance_within(tsrs, lv.CRITERION))
    sd = float(pd.Series(tsrs).std())  # ddof 1
    assert row["sd_pts"] == pytest.approx(sd) and row["trainings_for_half"] == metrics.trainings_for_halfwidth(sd, 10.0)
    assert f"| {metrics.trainings_for_halfwidth(sd, 10.0)} ({sd:.1f}) |" in lv.markdown(df, [])
    three = df[df["lever"] == "noise_b1_here"].iloc[0]  # three trainings: no share, sd or count printed
    assert pd.isna(three["sd_pts"]) and pd.isna(three["trainings_for_half"]) and pd.isna(three["share_within"])
    # the retrained seeds alone keep their own row in the fresh-seeds group
    assert df[(df["lever"] == "noise_b1_here") & (df["model"] == "cvae_lstm")].iloc[0]["successes"] == "10 11 12"
    spread[0]["dev_n_starts"] = 40
    pd.DataFrame(spread).to_csv(t / "seed_spread.csv", index=False)
    with pytest.raises(StageError, match="development starts"):
        lv.lever_rows(tmp_path)


def test_paper_protocol_is_one_row_over_its_six_seeds(tmp_path):
    """paper_protocol.csv (experiments/paper_protocol.toml) gets its own row over its six
    trainings, with the share of 3 within the criterion; without the file it is named missing."""
    lv = _load()
    _arms(tmp_path)
    df, missing = lv.lever_rows(tmp_path)
    assert "paper_protocol.csv" in missing and "protocol_paper" not in set(df["lever"])
    vals = (36, 38, 30, 20, 40, 35)
    pd.DataFrame([dict(case="paper", task="pick_and_place", model="act", seed=s, successes=v, n=50, failures="",
                       val_rec=0.5) for s, v in enumerate(vals)]).to_csv(
        tmp_path / "tables" / "paper_protocol.csv", index=False)
    df, missing = lv.lever_rows(tmp_path)
    row = df[df["lever"] == "protocol_paper"]
    assert "paper_protocol.csv" not in missing and len(row) == 1
    row = row.iloc[0]
    assert row["trainings"] == "s0 s1 s2 s3 s4 s5" and row["successes"] == "36 38 30 20 40 35"
    assert row["range_pts"] == pytest.approx(40.0) and not row["within_criterion"]
    assert row["share_within"] == pytest.approx(metrics.chance_within([2.0 * v for v in vals], lv.CRITERION))
    assert row["group"] == "six seeds: the paper's protocol"
    assert "paper_protocol_proposed.csv" in missing
    pd.DataFrame([dict(case="paper", task="pick_and_place", model="act_proposed", seed=s, successes=v, n=50,
                       failures="", val_rec=0.4) for s, v in enumerate((30, 45, 35))]).to_csv(
        tmp_path / "tables" / "paper_protocol_proposed.csv", index=False)
    df, missing = lv.lever_rows(tmp_path)
    row = df[df["lever"] == "protocol_proposed_paper"].iloc[0]  # ACT (Proposed)'s three: a row of their own
    assert "paper_protocol_proposed.csv" not in missing and row["model"] == "act_proposed"
    assert row["successes"] == "30 45 35" and row["range_pts"] == pytest.approx(30.0) and not row["within_criterion"]
    assert row["group"] == "the paper's protocol for ACT (Proposed)"


def test_sources_that_disagree_on_the_same_trainings_are_refused(tmp_path):
    lv = _load()
    _arms(tmp_path)
    _demos(tmp_path, person_act=(42, 40, 30))
    with pytest.raises(StageError, match="committed setting differs"):
        lv.lever_rows(tmp_path)


def test_no_source_is_an_error(tmp_path):
    with pytest.raises(StageError, match="none of the sources"):
        _load().lever_rows(tmp_path)


def test_committed_table_is_what_the_script_makes_of_the_committed_tables(tmp_path):
    """results/cpu/tables/levers.csv equals the overview of the committed study tables."""
    lv = _load()
    committed = ROOT / "results" / "cpu" / "tables"
    df, missing = lv.lever_rows(ROOT / "results" / "cpu")
    assert not missing, missing
    out = tmp_path / "levers.csv"
    df.to_csv(out, index=False)
    assert out.read_text() == (committed / "levers.csv").read_text()
    assert lv.markdown(df, missing) == (committed / "levers.md").read_text()
