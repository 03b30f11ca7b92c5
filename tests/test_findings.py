"""check_findings (the paper's four §4 findings) and their wording in summary.md, on hand-made tables.

Every expected verdict is stated by hand from the numbers. The numbers at a threshold's edge are
chosen so that the comparison the code makes is exact in binary (e.g. 0.05 - 0.0 is the double
0.05 itself, 0.0 + 0.005 is the double 0.005); the other side of each edge is tested too, one step
(2e-9) beyond the 1e-9 the code allows for rounding.
"""


import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import analysis.report as report
from analysis.report import Finding, check_findings, write_report

CLAIM = {
    1: "the lost ratio falls as the fleet grows from 4 towards 16 robots (by at least 5 points, "
       "never rising by more than 0.5)",
    2: "about 16 robots intercept (nearly) all items: g_e at 16 ≤ 1%",
    3: "with the rule the fleet is reliable (g_e ≤ 1%) from 14 to 30 robots and degrades "
       "(g_e > 1% and above g_e(30)) beyond 30",
    4: "without the rule, fleets of 30-32 robots vary strongly from run to run (range ≥ 5 points "
       "and over twice that at 14-24 robots or with the rule), through s3 robots in the corridor",
}
CLAIM_UNDECIDED = {
    3: "with the rule reliable from 14 to 30 robots, degrading beyond",
    4: "without the rule, high variability at 30-32 robots",
}


def table(off: dict, on: dict) -> pd.DataFrame:
    """A g_e table as global_evaluation makes it (only the columns check_findings reads)."""
    rows = [(n, False, g) for n, g in off.items()] + [(n, True, g) for n, g in on.items()]
    return pd.DataFrame(rows, columns=["n_robots", "corridor_rule", "g_e"])


def runs(rows: list[tuple[int, bool, float, int]] = ()) -> pd.DataFrame:
    """A runs frame: (n_robots, corridor_rule, lost_ratio, corridor_incursions) per run."""
    return pd.DataFrame({
        "n_robots": pd.Series([r[0] for r in rows], dtype="int64"),
        "corridor_rule": pd.Series([r[1] for r in rows], dtype="bool"),
        "lost_ratio": pd.Series([r[2] for r in rows], dtype="float64"),
        "corridor_incursions": pd.Series([r[3] for r in rows], dtype="int64"),
    })


def finding(number: int, t: pd.DataFrame, r: pd.DataFrame | None = None) -> Finding:
    found = check_findings(t, runs() if r is None else r)
    assert [f.number for f in found] == [1, 2, 3, 4]
    return found[number - 1]


#: thresholds are compared up to report.EDGE = 1e-9 (rounding); one step beyond it decides
BEYOND = 2e-9


def below(x: float) -> float:
    return x - BEYOND


def above(x: float) -> float:
    return x + BEYOND


def test_thresholds_are_compared_up_to_rounding():
    """0.30 - 0.25 is 0.04999999999999999 in floating point: still a fall of 5 points, and a range
    of lost ratios from 0.25 to 0.30 is a range of 5 points."""
    assert 0.30 - 0.25 < 0.05
    t = table({4: 0.30, 16: 0.25}, {4: 0.30, 16: 0.25})
    assert finding(1, t).holds is True
    assert report.EDGE == 1e-9


# -- the verdict words -----------------------------------------------------------------------------
def test_the_three_verdict_words_are_distinct_and_exact():
    assert Finding(1, "c", True, "e").mark == "reproduced"
    assert Finding(1, "c", False, "e").mark == "not reproduced"
    assert Finding(1, "c", None, "e").mark == "not evaluated"


# -- finding 1: the lost ratio falls from the smallest fleet towards 16 ----------------------------
def test_finding_1_holds_on_a_steady_fall_with_both_rules():
    f = finding(1, table({4: 0.25, 8: 0.125, 12: 0.0625, 16: 0.0, 20: 0.5},
                         {4: 0.5, 8: 0.25, 12: 0.125, 16: 0.0}))
    assert (f.holds, f.mark, f.claim) == (True, "reproduced", CLAIM[1])
    # sizes above 16 (20 robots, 50%) are not part of the fall
    assert f.evidence == ("rule off: 4: 25.00%, 8: 12.50%, 12: 6.25%, 16: 0.00%; "
                          "rule on: 4: 50.00%, 8: 25.00%, 12: 12.50%, 16: 0.00%")


def test_finding_1_fails_when_one_rule_falls_by_less_than_5_points():
    f = finding(1, table({4: 0.25, 16: 0.0}, {4: 0.0625, 16: 0.03125}))  # a 3.125-point fall
    assert (f.holds, f.mark) == (False, "not reproduced")


def test_finding_1_fails_on_a_rise_of_more_than_half_a_point_on_the_way():
    f = finding(1, table({4: 0.25, 8: 0.0, 12: 0.0078125, 16: 0.0},  # 0.78-point rise at 12
                         {4: 0.25, 8: 0.125, 16: 0.0}))
    assert (f.holds, f.mark) == (False, "not reproduced")


@pytest.mark.parametrize("first, holds", [
    (0.05, True),  # a fall of exactly 5 points: 0.05 - 0.0 >= 0.05
    (below(0.05), False),  # the largest double below 5 points
    (0.0499, False),
    (0.0501, True),
])
def test_finding_1_fall_of_5_points_is_the_edge(first, holds):
    f = finding(1, table({4: first, 16: 0.0}, {4: 0.25, 16: 0.0}))
    assert f.holds is holds


@pytest.mark.parametrize("rise, holds", [
    (0.005, True),  # a rise of exactly 0.5 point: 0.005 <= 0.0 + 0.005
    (above(0.005), False),
    (0.0050001, False),
    (0.0049, True),
])
def test_finding_1_tolerates_a_rise_of_half_a_point(rise, holds):
    f = finding(1, table({4: 0.25, 8: 0.0, 12: rise, 16: 0.0}, {4: 0.25, 16: 0.0}))
    assert f.holds is holds


@pytest.mark.parametrize("sizes", [[4, 8, 12], [16, 20], [20, 30]])
def test_finding_1_is_not_evaluated_without_sizes_up_to_16(sizes):
    g = {n: 0.0 for n in sizes}
    f = finding(1, table(g, g))
    assert (f.holds, f.mark, f.evidence, f.claim) == (None, "not evaluated",
                                                      "needs sizes up to 16", CLAIM[1])


def test_finding_1_is_decided_by_the_rules_that_have_every_size():
    """The rule on lacks 8 robots (its runs failed, say): only the rule off decides, and says so."""
    f = finding(1, table({4: 0.25, 8: 0.125, 16: 0.0}, {4: 0.0, 16: 0.5}))
    assert f.holds is True
    assert f.evidence == "rule off: 4: 25.00%, 8: 12.50%, 16: 0.00%"


# -- finding 2: 16 robots intercept (nearly) all items ---------------------------------------------
def test_finding_2_holds_when_both_rules_lose_at_most_1_percent_at_16():
    f = finding(2, table({8: 0.5, 16: 0.0}, {16: 0.005}))
    assert (f.holds, f.mark, f.claim) == (True, "reproduced", CLAIM[2])
    assert f.evidence == "g_e(16, rule off) = 0.00%; g_e(16, rule on) = 0.50%"


def test_finding_2_fails_when_one_rule_loses_more():
    f = finding(2, table({16: 0.0}, {16: 0.0625}))
    assert (f.holds, f.mark) == (False, "not reproduced")
    assert f.evidence == "g_e(16, rule off) = 0.00%; g_e(16, rule on) = 6.25%"


@pytest.mark.parametrize("g, holds", [
    (0.01, True),  # exactly 1%: 0.01 <= 0.01
    (above(0.01), False),
    (0.010001, False),  # 1.0001%
    (0.0099, True),
])
def test_finding_2_edge_is_1_percent_inclusive(g, holds):
    assert finding(2, table({16: g}, {16: g})).holds is holds
    assert finding(2, table({16: 0.0}, {16: g})).holds is holds
    assert finding(2, table({16: g}, {16: 0.0})).holds is holds


def test_finding_2_is_not_evaluated_without_16_robots():
    f = finding(2, table({14: 0.0, 18: 0.0}, {14: 0.0, 18: 0.0}))
    assert (f.holds, f.mark, f.evidence) == (None, "not evaluated", "needs 16 robots")


def test_finding_2_with_16_robots_for_one_rule_only():
    f = finding(2, table({16: 0.5}, {14: 0.0}))
    assert (f.holds, f.evidence) == (False, "g_e(16, rule off) = 50.00%")


# -- finding 3: with the rule, reliable from 14 to 30, degrading beyond ----------------------------
def test_finding_3_holds_and_only_the_rule_on_counts():
    f = finding(3, table({14: 0.5, 20: 0.5, 30: 0.5, 32: 0.0, 34: 0.0},  # the rule off: ignored
                         {12: 0.25, 14: 0.005, 20: 0.0, 30: 0.0025, 32: 0.0125, 34: 0.25}))
    assert (f.holds, f.mark, f.claim) == (True, "reproduced", CLAIM[3])
    # 12 robots is below the reliable range and not part of the worst g_e
    assert f.evidence == ("with the rule, worst g_e for 14..30 robots = 0.50%; "
                          "beyond 30: 32: 1.25%, 34: 25.00%")


def test_finding_3_fails_when_a_fleet_between_14_and_30_loses_too_much():
    f = finding(3, table({}, {14: 0.0, 20: 0.0625, 30: 0.0, 32: 0.25}))
    assert (f.holds, f.mark) == (False, "not reproduced")
    assert f.evidence == "with the rule, worst g_e for 14..30 robots = 6.25%; beyond 30: 32: 25.00%"


def test_finding_3_fails_when_larger_fleets_do_not_degrade():
    f = finding(3, table({}, {14: 0.0, 30: 0.0, 32: 0.0, 34: 0.0}))
    assert (f.holds, f.mark) == (False, "not reproduced")


@pytest.mark.parametrize("worst, holds", [
    (0.01, True),  # exactly 1%: 0.01 <= 0.01
    (above(0.01), False),
    (0.010001, False),
])
def test_finding_3_worst_g_e_of_1_percent_is_the_edge(worst, holds):
    for at in (14, 20, 30):
        on = {14: 0.0, 20: 0.0, 30: 0.0, 32: 0.25} | {at: worst}
        assert finding(3, table({}, on)).holds is holds, at


@pytest.mark.parametrize("g32, holds", [
    (0.005, False),  # equal to g_e(30): not above it
    (above(0.005), True),
    (0.0050001, True),
    (0.0025, False),
])
def test_finding_3_every_fleet_beyond_30_must_lose_more_than_30(g32, holds):
    f = finding(3, table({}, {14: 0.0, 30: 0.005, 32: g32, 34: 0.25}))
    assert f.holds is holds


@pytest.mark.parametrize("g34, holds", [
    (0.01, False),  # the worst beyond 30 is exactly 1%: not more than 1%
    (above(0.01), True),
    (0.010001, True),
])
def test_finding_3_some_fleet_beyond_30_must_lose_more_than_1_percent(g34, holds):
    f = finding(3, table({}, {14: 0.0, 30: 0.005, 32: 0.0075, 34: g34}))
    assert f.holds is holds


@pytest.mark.parametrize("on", [
    {14: 0.0, 20: 0.0, 30: 0.0},  # nothing beyond 30
    {14: 0.0, 20: 0.0, 32: 0.25},  # no 30
    {32: 0.25, 34: 0.5},  # nothing from 14 to 30
    {},  # no rule at all
])
def test_finding_3_is_not_evaluated_without_the_sizes_it_needs(on):
    off = {14: 0.0, 20: 0.0, 30: 0.0, 32: 0.25, 34: 0.5}  # the rule off has them all: no help
    f = finding(3, table(off, on))
    assert (f.holds, f.mark, f.claim, f.evidence) == (
        None, "not evaluated", CLAIM_UNDECIDED[3], "needs sizes 14..30 and above 30 with the rule")


def test_finding_3_with_sizes_missing_from_the_rule_on_only():
    """The rule off has 20 and 34 robots, the rule on not (their runs failed): finding 3 is decided
    from the sizes the rule on has, rather than failing on the missing ones."""
    off = {14: 0.0, 20: 0.0, 30: 0.0, 32: 0.0, 34: 0.0}
    f = finding(3, table(off, {14: 0.0, 30: 0.005, 32: 0.25}))
    assert (f.holds, f.evidence) == (
        True, "with the rule, worst g_e for 14..30 robots = 0.50%; beyond 30: 32: 25.00%")


# -- finding 4: without the rule, high run-to-run variability at 30-32 ----------------------------
OFF, ON = False, True


def test_finding_4_holds_and_its_evidence():
    r = runs([(30, OFF, 0.0, 0), (30, OFF, 0.25, 8), (32, OFF, 0.125, 4),
              (16, OFF, 0.0, 0), (20, OFF, 0.0625, 0),
              (30, ON, 0.0, 0), (32, ON, 0.0625, 0),
              (34, OFF, 0.0, 0), (12, OFF, 1.0, 0), (25, OFF, 1.0, 0)])  # outside both ranges
    f = finding(4, table({}, {}), r)
    # range 25 points at 30-32, against 6.25 at 14-24 and 6.25 with the rule: 25 > 2 * 6.25
    assert (f.holds, f.mark, f.claim) == (True, "reproduced", CLAIM[4])
    assert f.evidence == ("without the rule, range of lost ratios at 30-32 robots = 25.00% "
                          "(worst run 25.00%) against 6.25% at 14-24 robots and 6.25% at 30-32 "
                          "with the rule; mean s3 corridor entries per run 4.0, correlation with "
                          "the lost ratio 1.00")


def test_finding_4_has_no_correlation_when_every_crowded_run_loses_the_same():
    r = runs([(30, OFF, 0.0, 3), (32, OFF, 0.0, 5), (14, OFF, 0.0, 0), (24, OFF, 0.0, 0)])
    f = finding(4, table({}, {}), r)
    assert f.holds is False
    assert f.evidence.endswith("mean s3 corridor entries per run 4.0, correlation with the lost "
                               "ratio nan")


def test_finding_4_fails_on_a_small_range():
    r = runs([(30, OFF, 0.0, 0), (32, OFF, 0.03125, 1), (14, OFF, 0.0, 0), (24, OFF, 0.0, 0)])
    f = finding(4, table({}, {}), r)
    assert (f.holds, f.mark) == (False, "not reproduced")


@pytest.mark.parametrize("worst, holds", [
    (0.05, True),  # a range of exactly 5 points: 0.05 - 0.0 >= 0.05
    (below(0.05), False),
    (0.0499, False),
])
def test_finding_4_range_of_5_points_is_the_edge(worst, holds):
    r = runs([(30, OFF, 0.0, 0), (32, OFF, worst, 3), (14, OFF, 0.0, 0), (24, OFF, 0.0, 0)])
    assert finding(4, table({}, {}), r).holds is holds


@pytest.mark.parametrize("other, holds", [
    (0.25, False),  # the range at 30-32 (50 points) is exactly twice the other: not over twice
    (above(0.25), False),
    (below(0.25), True),
    (0.2499, True),
])
def test_finding_4_range_must_be_over_twice_that_at_14_24_and_with_the_rule(other, holds):
    big = [(30, OFF, 0.0, 0), (30, OFF, 0.5, 9)]
    at_14_24 = runs(big + [(14, OFF, 0.0, 0), (24, OFF, other, 0)])
    with_rule = runs(big + [(14, OFF, 0.0, 0), (24, OFF, 0.0, 0),
                            (30, ON, 0.0, 0), (32, ON, other, 0)])
    assert finding(4, table({}, {}), at_14_24).holds is holds
    assert finding(4, table({}, {}), with_rule).holds is holds


def test_finding_4_a_single_run_with_the_rule_has_no_range():
    r = runs([(30, OFF, 0.0, 0), (30, OFF, 0.5, 9), (14, OFF, 0.0, 0), (24, OFF, 0.0, 0),
              (30, ON, 1.0, 0)])
    f = finding(4, table({}, {}), r)
    assert f.holds is True and "against 0.00% at 14-24 robots and 0.00% at 30-32 with the rule" \
        in f.evidence


@pytest.mark.parametrize("rows", [
    [(30, OFF, 0.0, 0), (14, OFF, 0.0, 0), (24, OFF, 0.0, 0)],  # one run at 30-32
    [(30, OFF, 0.0, 0), (32, OFF, 0.5, 9), (24, OFF, 0.0, 0)],  # one run at 14-24
    [(30, OFF, 0.0, 0), (32, OFF, 0.5, 9), (13, OFF, 0.0, 0), (25, OFF, 0.0, 0)],  # none in 14-24
    [(30, ON, 0.0, 0), (32, ON, 0.5, 9), (14, ON, 0.0, 0), (24, ON, 0.0, 0)],  # only with the rule
    [(34, OFF, 0.0, 0), (34, OFF, 0.5, 9), (14, OFF, 0.0, 0), (24, OFF, 0.0, 0)],  # 34, not 30-32
    [],
])
def test_finding_4_is_not_evaluated_without_the_runs_it_needs(rows):
    f = finding(4, table({}, {}), runs(rows))
    assert (f.holds, f.mark, f.claim, f.evidence) == (
        None, "not evaluated", CLAIM_UNDECIDED[4], "needs 30-32 and 14-24 robots without the rule")


# -- the wording in summary.md and on the terminal -------------------------------------------------
SWEEP = [  # (n_robots, rule, lost ratios of its replicates, corridor incursions)
    (4, OFF, (0.25, 0.25), (0, 0)), (4, ON, (0.25, 0.25), (0, 0)),
    (16, OFF, (0.0, 0.0), (0, 0)), (16, ON, (0.0, 0.125), (0, 0)),
    (30, OFF, (0.0, 0.5), (0, 8)), (32, OFF, (0.25, 0.25), (4, 4)),
]
LINES = [
    f"1. **reproduced**: {CLAIM[1]}. rule off: 4: 25.00%, 16: 0.00%; rule on: 4: 25.00%, "
    "16: 6.25%.",
    f"2. **not reproduced**: {CLAIM[2]}. g_e(16, rule off) = 0.00%; g_e(16, rule on) = 6.25%.",
    f"3. **not evaluated**: {CLAIM_UNDECIDED[3]}. needs sizes 14..30 and above 30 with the rule.",
    f"4. **reproduced**: {CLAIM[4]}. without the rule, range of lost ratios at 30-32 robots = "
    "50.00% (worst run 50.00%) against 0.00% at 14-24 robots and 0.00% at 30-32 with the rule; "
    "mean s3 corridor entries per run 4.0, correlation with the lost ratio 1.00.",
]


@pytest.fixture
def reported(tmp_path, monkeypatch):
    """write_report on a hand-made runs.parquet (figures left out: not what is tested here)."""
    rows = [dict(n_robots=n, corridor_rule=rule, lost_ratio=lost, corridor_incursions=inc,
                 duration_s=600.0)
            for n, rule, losses, incs in SWEEP for lost, inc in zip(losses, incs, strict=True)]
    frame = pd.DataFrame(rows)
    frame["run_id"] = range(len(frame))
    frame["seed"] = range(100, 100 + len(frame))
    frame.to_parquet(tmp_path / "runs.parquet")
    monkeypatch.setattr(report, "boxplot_figures", lambda runs, folder: [])
    return write_report(tmp_path, command="fleet test", fig4c=False)


def test_summary_md_renders_each_verdict_exactly(reported):
    assert [(f.number, f.holds) for f in reported["findings"]] == \
        [(1, True), (2, False), (3, None), (4, True)]
    text = reported["summary"].read_text(encoding="utf-8")
    section = text.split("## Findings of the paper's §4\n\n", 1)[1].split("\n\n## Figures", 1)[0]
    assert section.split("\n") == LINES
    # "not reproduced" is never read as "reproduced": the bold verdicts are exactly these
    assert [line.split("**")[1] for line in section.split("\n")] == \
        ["reproduced", "not reproduced", "not evaluated", "reproduced"]


def test_the_terminal_prints_each_verdict_exactly(reported, tmp_path, capsys):
    from cli.commands import _print_report

    _print_report(reported, tmp_path)
    out = capsys.readouterr().out.splitlines()
    assert [line for line in out if line.startswith("finding ")] == [
        "finding 1: reproduced: rule off: 4: 25.00%, 16: 0.00%; rule on: 4: 25.00%, 16: 6.25%",
        "finding 2: not reproduced: g_e(16, rule off) = 0.00%; g_e(16, rule on) = 6.25%",
        "finding 3: not evaluated: needs sizes 14..30 and above 30 with the rule",
        "finding 4: reproduced: without the rule, range of lost ratios at 30-32 robots = 50.00% "
        "(worst run 50.00%) against 0.00% at 14-24 robots and 0.00% at 30-32 with the rule; mean "
        "s3 corridor entries per run 4.0, correlation with the lost ratio 1.00"]


def test_finding_4_counts_31_robots_among_30_32_and_a_range_up_to_rounding():
    r = runs([(31, False, 0.25, 3), (31, False, 0.30, 5), (20, False, 0.1, 0), (20, False, 0.1, 0)])
    f = finding(4, table({}, {}), r)
    assert f.holds is True  # 0.30 - 0.25 is a range of 5 points, over twice the 0 at 20 robots


# -- margins: how far each finding is from its thresholds (what a calibration search reads) ----------
def test_finding_margins_are_the_tightest_condition_by_hand():
    """Each margin, computed by hand: the smallest of the finding's conditions' slack."""
    t = table({4: 0.30, 8: 0.10, 16: 0.0}, {4: 0.20, 8: 0.05, 16: 0.004})
    # off: fall 0.30 - 0.05 = 0.25; rises -0.20, -0.10 -> 0.205, 0.105; on: fall 0.196 - 0.05 =
    # 0.146; rises -0.15, -0.046 -> 0.155, 0.051: the tightest is 0.051
    assert finding(1, t).margin == pytest.approx(0.051)
    assert finding(2, t).margin == pytest.approx(0.006)  # on: 0.01 - 0.004 (off: 0.01)
    t3 = table({}, {14: 0.0, 24: 0.002, 30: 0.004, 32: 0.03, 34: 0.05})
    # 0.01 - 0.004 = 0.006; 0.03 - 0.004, 0.05 - 0.004; 0.05 - 0.01: the tightest is 0.006
    assert finding(3, t3).margin == pytest.approx(0.006)
    r = runs([(30, False, 0.0, 0), (32, False, 0.4, 3), (16, False, 0.0, 0), (24, False, 0.05, 0),
              (30, True, 0.0, 0), (32, True, 0.1, 0)])
    # range 0.4: 0.4 - 0.05 = 0.35; against twice max(0.05, 0.1): 0.4 - 0.2 = 0.2
    assert finding(4, t, r).margin == pytest.approx(0.2)


def test_failing_findings_have_negative_margins_by_hand():
    t = table({4: 0.30, 16: 0.0}, {4: 0.20, 8: 0.22, 16: 0.03})
    assert finding(1, table({4: 0.30, 16: 0.0}, {4: 0.20, 8: 0.22, 16: 0.0})).margin == \
        pytest.approx(0.005 - 0.02)  # the rise of 2 points at 8 robots
    assert finding(2, t).margin == pytest.approx(0.01 - 0.03)
    t3 = table({}, {14: 0.0, 30: 0.004, 32: 0.003, 34: 0.02})
    assert finding(3, t3).margin == pytest.approx(0.003 - 0.004)  # 32 does not lose more than 30
    r = runs([(30, False, 0.0, 0), (32, False, 0.04, 0), (16, False, 0.0, 0), (24, False, 0.0, 0)])
    assert finding(4, t, r).margin == pytest.approx(0.04 - 0.05)


def test_undecided_findings_have_no_margin():
    found = check_findings(table({8: 0.1}, {8: 0.1}), runs())
    assert [f.margin for f in found] == [None, None, None, None]


ratios = st.sampled_from([0.0, 0.004, 0.01, 0.02, 0.05, 0.1, 0.3, 0.5, 0.8])


@settings(max_examples=100, deadline=None)
@given(off=st.lists(ratios, min_size=7, max_size=7), on=st.lists(ratios, min_size=7, max_size=7),
       lost=st.lists(st.tuples(st.sampled_from([16, 24, 30, 32]), st.booleans(), ratios),
                     min_size=4, max_size=12))
def test_a_margin_is_positive_exactly_when_its_finding_holds(off, on, lost):
    """Whatever the numbers: a finding that holds has a margin of at least -EDGE, one that fails
    at most EDGE (the verdict compares up to rounding; the margin is the slack itself)."""
    sizes = [4, 8, 16, 24, 30, 32, 34]
    found = check_findings(table(dict(zip(sizes, off)), dict(zip(sizes, on))),
                           runs([(n, rule, g, 0) for n, rule, g in lost]))
    for f in found:
        if f.holds is None:
            assert f.margin is None
        elif f.holds:
            assert f.margin >= -report.EDGE
        else:
            assert f.margin <= report.EDGE
