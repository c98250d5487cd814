"""The docs show the committed tables, they do not copy them by hand: every table block in
README.md and docs/*.md equals the generated file it names (scripts/sync_doc_tables.py writes
them), every number and text the prose quotes equals its cell, and every file the docs link to
under results/ exists. The docs say what the reproduction shows, not how the project was built."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from common.io import load_script

ROOT = Path(__file__).resolve().parent.parent
sync = load_script(ROOT / "scripts" / "sync_doc_tables.py", "sync_docs")


def test_doc_tables_equal_the_generated_tables():
    n = 0
    for doc in sync.doc_files():
        for m in sync.BLOCK.finditer(doc.read_text()):
            generated = (ROOT / m.group("path")).read_text().strip() + "\n"
            assert m.group("body") == generated, f"{doc.name}'s copy of {m.group('path')} is stale"
            n += 1
    assert n >= 5, "the docs embed (almost) no generated table"


def test_numbers_quoted_in_the_prose_equal_their_cells():
    n = 0
    for doc in sync.doc_files():
        for m in sync.QUOTE.finditer(doc.read_text()):
            if not sync.committed(m.group("path")):
                continue  # a figure of an earlier regeneration, and a shallow clone
            value = sync.quoted_value(m.group("path"), m.group("query"), m.group("col"))
            assert m.group("num") == sync.format_like(m.group("num"), value), \
                f"{doc.name} quotes {m.group('num')} for {m.group('path')}?{m.group('query')}#{m.group('col')} = {value}"
            n += 1
    assert n >= 10, "the docs' prose quotes (almost) no checked number"


def test_text_quoted_in_the_docs_equals_its_cells():
    """Verdicts and cells of values quoted as text (README's claims table) equal their cells,
    claims.json's dict fields written as the claims table writes them."""
    n = 0
    for doc in sync.doc_files():
        for m in sync.TEXT.finditer(doc.read_text()):
            if not sync.committed(m.group("path")):
                continue
            cell = sync.quoted_cell(m.group("path"), m.group("query"), m.group("col"))
            assert m.group("text") == cell, \
                f"{doc.name} quotes {m.group('text')!r} for {m.group('path')}?{m.group('query')}#{m.group('col')} = {cell!r}"
            n += 1
    assert n >= 20, "README's claims table quotes (almost) no verdict"


def test_a_stale_quoted_text_is_detected():
    seeds, claims = "results/cpu/tables/seeds.csv", "results/cpu/tables/claims.json"
    text = f"claim 2 is **reproduced twice**<!-- = {seeds}?id=2#pooled_raw --> here"
    verdict = sync.quoted_cell(seeds, "id=2", "pooled_raw")
    assert sync.synced(text) == text.replace("reproduced twice", verdict)
    paper = sync.synced(f"| *old*<!-- = {claims}?id=1#paper --> |")
    assert paper.startswith("| *MDE z2-temp proposed ") and "; MDE z1-phys baseline " in paper
    claims_md = (ROOT / "results/cpu/tables/claims.md").read_text()
    for i in range(1, 12):  # as the claims table writes them, in the claim's order
        assert f"| {sync.quoted_cell(claims, f'id={i}', 'paper')}" in claims_md, i
        assert f"| {sync.quoted_cell(claims, f'id={i}', 'ours_raw')} |" in claims_md, i


# What the docs must not say: how the project was built (its issue numbers, its work periods)
# rather than what it shows; a run is named by its commit or date. Code in backticks is exempt.
BUILD_WORDS = re.compile(r"\bissues?\b|#\d+\b|\bsessions?\b|\bsprints?\b|\bwork period|\bpull request|"
                         r"\bPR ?#?\d|\btickets?\b|\bmilestones?\b", re.I)


def test_docs_name_no_issue_or_work_period():
    found = []
    for doc in sync.doc_files():
        for i, line in enumerate(doc.read_text().splitlines(), 1):
            prose = re.sub(r"`[^`]*`", "", line)
            found += [f"{doc.name}:{i}: {m.group(0)!r}" for m in BUILD_WORDS.finditer(prose)]
    assert not found, found


def test_the_build_words_check_catches_them():
    for text in ("(issue 23)", "see #24", "the previous session", "Issue 22's pass", "PR 12"):
        assert BUILD_WORDS.search(text), text
    for text in ("`Session.tick`", "claim 9", "[runs](RESULTS.md#measured-figures)"):
        assert not BUILD_WORDS.search(re.sub(r"`[^`]*`", "", text)), text


def test_readme_is_short_and_opens_with_the_commands_then_the_claims():
    """A newcomer's five minutes: the commands on the first screen, the paper beside ours next."""
    text = (ROOT / "README.md").read_text()
    assert len(text.encode()) <= 12_000, f"README.md is {len(text.encode())} bytes"
    lines = text.splitlines()
    first = "\n".join(lines[:20])
    assert "bash reproduce_all.sh" in first and "--from-checkpoints" in first and "run_tests.sh" in first
    table = next(i for i, line in enumerate(lines) if line.startswith("| # |"))
    assert table < 40 and "paper" in lines[table] and "verdict" in lines[table]


def test_a_stale_quoted_number_is_detected(tmp_path):
    csv = "results/cpu/tables/starts.csv"
    value = sync.quoted_value(csv, "task=wiping&model=act&kind=starts", "tsr")
    text = f"ACT succeeds in 1.0%<!-- = {csv}?task=wiping&model=act&kind=starts#tsr --> of its starts"
    assert sync.format_like("1.0", value) in sync.synced(text)
    if round(value, 1) != 1.0:
        assert sync.synced(text) != text


def test_a_stale_copy_is_detected():
    text = ("x\n<!-- table: results/cpu/tables/oracle.md -->\nold numbers\n<!-- end table -->\n")
    assert sync.synced(text) != text and "old numbers" not in sync.synced(text)


def test_linked_result_files_exist():
    for doc in sync.doc_files():
        for target in re.findall(r"\]\(((?:\.\./)?results/[^)#\s]+)\)", doc.read_text()):
            path = (doc.parent / target).resolve()
            assert path.exists(), f"{doc.name} links to {target}, which does not exist"


def _anchor(heading: str) -> str:
    """GitHub's anchor of a Markdown heading."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def test_links_between_the_docs_reach_their_sections():
    """Every link from README.md or docs/ to a section (FILE.md#anchor or #anchor) names a heading
    that exists, so moving a section cannot leave a dead link."""
    for doc in sync.doc_files():
        for target, anchor in re.findall(r"\]\(([\w./-]*\.md|)#([\w-]+)\)", doc.read_text()):
            path = (doc.parent / target).resolve() if target else doc
            assert path.exists(), f"{doc.name} links to {target}, which does not exist"
            headings = {_anchor(h) for h in re.findall(r"^#+ (.+)$", path.read_text(), re.M)}
            assert anchor in headings, f"{doc.name} links to {target}#{anchor}, no such heading"


def test_files_the_code_names_exist():
    """Every docs/*.md and tests/test_*.py that a module, stage or test names in its text exists
    (the robot model once pointed to a design card and a robot test file that were not there)."""
    named = set()
    for path in [*ROOT.glob("*.py"), *ROOT.glob("common/**/*.py"), *ROOT.glob("scripts/**/*.py"), *ROOT.glob("tests/**/*.py")]:
        named |= {(m, path.name) for m in re.findall(r"\b((?:docs/[\w.-]+\.md)|(?:tests/(?:\w+/)?test_\w+\.py))", path.read_text())}
    assert named, "no reference found: the pattern is broken"
    missing = sorted(f"{ref} (in {src})" for ref, src in named if not (ROOT / ref).exists())
    assert not missing, missing


def test_the_docs_type_no_measured_number_by_hand():
    found = {doc.name: sync.unpointed_numbers(doc.read_text()) for doc in sync.doc_files()}
    found = {k: v for k, v in found.items() if v}
    assert not found, f"numbers without a pointer: {found}"


def test_the_unpointed_number_check_catches_them():
    csv = "results/cpu/tables/starts.csv?task=wiping&model=act&kind=starts#tsr"
    assert sync.unpointed_numbers("ACT succeeds in 85% of its starts") == ["ACT succeeds in 85%"]
    assert len(sync.unpointed_numbers("12 of 50 starts, 20 points apart")) == 2
    assert len(sync.unpointed_numbers("7/39 rollouts, 1/log(i+1) weights, results/cpu/seed1/x")) == 1
    assert not sync.unpointed_numbers("a [95% interval] on each cell")  # an interval's level
    assert not sync.unpointed_numbers("ci_lo, ci_hi (bootstrap 95% over the sets; Wilson 95%)")
    assert not sync.unpointed_numbers(f"ACT succeeds in 85<!-- = {csv} -->% of `a 10% tail` starts")
    assert not sync.unpointed_numbers(f"```\n90% in a code block\n```\n(reached 3<!-- = {csv} --> of 50)")
    assert not sync.unpointed_numbers(f"| 8 | all at TSR ≥ 90% | *TSR ACT 59.0% [42.9, 74.0]*<!-- = {csv} --> |")
    assert sync.unpointed_numbers("| 8 | all at TSR ≥ 90% | 59.0% |") == ["| 59.0%"]
    # a quoted text hides no prose after it
    found = sync.unpointed_numbers(f"*verdict*<!-- = {csv} --> then 12% of them, 3<!-- = {csv} -->")
    assert len(found) == 1 and found[0].endswith("then 12%")
    fixed = "<!-- fixed: common/evaluate/metrics.py:SEEDS_WITHIN_PTS -->"
    assert not sync.unpointed_numbers(f"the seeds lie within 20{fixed} points")
    assert sync.unpointed_numbers("the seeds lie within 20<!-- a note --> points")  # not a pointer
    assert len(sync.unpointed_numbers("it closes 12–37 mm above, with 2.41 nats of KL")) == 2
    assert not sync.unpointed_numbers("2 mmol, 3 nautical miles, 12<!-- = " + csv + " --> mm")
    # the settings' units: a step budget, a control period, a rate, epochs
    assert len(sync.unpointed_numbers("3200 steps of 2 ms at 25 Hz, 1 step, 5000 epochs")) == 5
    assert not sync.unpointed_numbers("2 msec, 3 stepsize, 4 Hzx, 40<!-- once: scripts/bench --> ms")


def test_settings_point_at_constants_experiments_and_benchmarks():
    paper = "common/paper.py"
    # a constant computed from earlier ones (LEARNING_PERIOD_S = CONTROL_PERIOD_S * DOWNSAMPLE),
    # written in ms and as a frequency
    assert sync.fixed_values(paper, "LEARNING_PERIOD_S") == [0.04]
    assert sync.fixed_ok("40", paper, "LEARNING_PERIOD_S") and sync.fixed_ok("25", paper, "LEARNING_PERIOD_S")
    assert not sync.fixed_ok("20", paper, "LEARNING_PERIOD_S")
    # an experiment's key, every value it takes; a factor after the name
    assert sync.fixed_ok("92", "experiments/ablation_latent.toml", "steps")
    assert not sync.fixed_ok("93", "experiments/ablation_latent.toml", "steps")
    assert sync.fixed_ok("320", "03_train.py", "CPU_STEPS", "/10")
    assert sync.fixed_ok("6400", "03_train.py", "CPU_STEPS", "*2")
    assert not sync.fixed_ok("3200", "03_train.py", "CPU_STEPS", "/10")
    assert sync.stale_fixed("at 321<!-- fixed: 03_train.py:CPU_STEPS/10 --> steps")
    with pytest.raises(ValueError, match="no key"):
        sync.fixed_values("experiments/ablation_latent.toml", "no_such_key")
    with pytest.raises(ValueError, match="assigns no constant"):
        sync.fixed_values(paper, "NO_SUCH_CONSTANT")
    # the robot's published numbers: a tuple of rows with np.pi-based ranges, and a constant the
    # doc rounds to its decimals (an integer is never a rounding)
    robot = "common/sim/robot.py"
    joints = sync.fixed_values(robot, "JOINTS")
    assert 0.041 in joints and any(abs(v + 157 * 3.141592653589793 / 180) < 1e-12 for v in joints)
    assert sync.fixed_ok("4.817", robot, "MAX_JOINT_SPEED") and not sync.fixed_ok("4.818", robot, "MAX_JOINT_SPEED")
    assert not sync.fixed_ok("5", robot, "MAX_JOINT_SPEED")
    # one row of the table of rows: joint 3's effort is 4 N m, joint 1's 10
    assert sync.fixed_ok("4", robot, "JOINTS[2]") and not sync.fixed_ok("10", robot, "JOINTS[2]")
    with pytest.raises(ValueError, match="no item"):
        sync.fixed_values(robot, "JOINTS[9]")
    # an angle in radians written in degrees: joint 1 turns ±157°, joint 4's limit is −2.775 rad
    assert sync.fixed_ok("157", robot, "JOINTS[0]") and not sync.fixed_ok("161", robot, "JOINTS[3]")
    assert sync.fixed_ok("−159.0", robot, "JOINTS[3]") and not sync.fixed_ok("−159", robot, "JOINTS[3]")
    # a figure measured once names what measured it, which must exist
    assert not sync.doc_problems("1.2<!-- once: scripts/bench/bench_models.py --> ms")
    found = sync.doc_problems("1.2<!-- once: scripts/bench/no_such_bench.py --> ms")
    assert len(found) == 1 and found[0].startswith("once mark names no file")


def test_a_file_is_read_as_an_earlier_commit_holds_it():
    from common.io import git_show
    if git_show("HEAD", "README.md") is None:
        pytest.skip("not a git clone")
    assert git_show("HEAD", "README.md").startswith("# ")
    assert git_show("HEAD", "no/such/file.md") is None
    assert git_show("0" * 40, "README.md") is None  # a commit this clone lacks
    assert sync.committed("README.md") and not sync.committed("README.md@" + "0" * 40)


def test_fixed_numbers_equal_their_constants():
    n = 0
    for doc in sync.doc_files():
        text = doc.read_text()
        assert not sync.stale_fixed(text), f"{doc.name}: {sync.stale_fixed(text)}"
        missing = [m.group(0) for m in sync.ONCE.finditer(text) if not (ROOT / m.group("path")).exists()]
        assert not missing, f"{doc.name}: once marks name no file: {missing}"
        n += len(sync.FIXED.findall(text))
    assert n >= 10, "the docs mark (almost) no fixed number"


def test_a_wrong_fixed_number_and_a_sum_are_read_right():
    fixed = "<!-- fixed: common/evaluate/metrics.py:SEEDS_WITHIN_PTS -->"
    assert not sync.stale_fixed(f"within 20{fixed} points")
    assert sync.stale_fixed(f"within 25{fixed} points") == [f"25{fixed}"]
    assert sync.fixed_ok("90", "common/evaluate/claims.py", "PP_HIGH_TSR")
    assert sync.fixed_ok("60", "common/sim/robot.py", "FINGER_LENGTH")  # 0.060 m, written in mm
    assert not sync.fixed_ok("61", "common/sim/robot.py", "FINGER_LENGTH")
    assert sync.tally("block missed 25; gripper opened mid-air 1; block missed 2", "block missed") == 27
    assert sync.tally("", "block missed") == 0
    seeds = "results/cpu/tables/results_seeds.csv"
    cell = sync.quoted_cell(seeds, "task=wiping&model=act&metric=tsr", "values").split()
    assert sync.quoted_value(seeds, "task=wiping&model=act&metric=tsr", "item:values/2") == float(cell[2])
    rows = sync.matching_rows("results/cpu/tables/demos_seeds.csv", "case=person&model=act")
    assert len(rows) == 3
    with pytest.raises(ValueError, match="3 rows"):  # one cell of three: the query must name one row
        sync.quoted_value("results/cpu/tables/demos_seeds.csv", "case=person&model=act", "successes")
    assert sync.quoted_value("results/cpu/tables/demos_seeds.csv", "case=person&model=act",
                             "sum:successes") == sum(float(x) for x in rows["successes"])


def test_the_problems_report_names_each_kind():
    csv = "results/cpu/tables/starts.csv?task=wiping&model=act&kind=starts"
    good = sync.format_like("1", sync.quoted_value(csv.split("?")[0], csv.split("?")[1], "successes"))
    fixed = "<!-- fixed: common/evaluate/metrics.py:SEEDS_WITHIN_PTS -->"
    assert not sync.doc_problems(f"{good}<!-- = {csv}#successes --> of 50, within 20{fixed} points")
    found = sync.doc_problems(f"{int(good) + 1}<!-- = {csv}#successes --> of 50, 12% by hand, "
                              f"within 25{fixed} points, 3<!-- = {csv}#no_such_column -->")
    kinds = ["no pointer", "stale", "broken pointer", "fixed number differs from its constant"]
    assert len(found) == len(kinds) and all(line.startswith(k) for line, k in zip(found, kinds))
