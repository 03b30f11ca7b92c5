"""The sensitivity analysis in-process (fast enough to run against planted bugs,
benchmarks/mutation.py): SALib's analyses through our code on functions whose indices are known,
the replicates of a sample point, the unit cube to parameter values, designs and their errors."""

import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import given
from hypothesis import strategies as st
from SALib.sample import morris as morris_sample
from SALib.sample import sobol as sobol_sample
from SALib.test_functions import Ishigami, Sobol_G
from test_sensitivity import BAD

from analysis.sensitivity import (
    SensitivityError,
    check_outputs,
    morris_indices,
    point_values,
    ranking_markdown,
    sobol_indices,
    summary_markdown,
)
from batch.config import ConfigError
from batch.sensitivity import Range, design_from_dict, parse_range, read_design
from batch.sweep import METRICS


def unit_problem(d):
    return {"num_vars": d, "names": [f"x{i}" for i in range(d)], "bounds": [[0.0, 1.0]] * d}


# -- our analysis code on functions whose indices are known ---------------------------------------
def test_morris_of_a_linear_function_gives_its_slopes_exactly():
    # y = 3 x0 - 2 x1 + 0 x2: every elementary effect of x_i is its slope, whatever the trajectory
    problem = unit_problem(3)
    X = morris_sample.sample(problem, 8, num_levels=4, seed=3)
    Y = 3 * X[:, 0] - 2 * X[:, 1] + 0 * X[:, 2]
    t = morris_indices(problem, X, Y, levels=4, seed=1).set_index("parameter")
    np.testing.assert_allclose(t["mu_star"], [3, 2, 0], atol=1e-12)
    np.testing.assert_allclose(t["mu"], [3, -2, 0], atol=1e-12)
    np.testing.assert_allclose(t["sigma"], [0, 0, 0], atol=1e-12)
    assert t.loc["x2", "mu_star"] == 0.0  # exactly: its effects are all exactly 0
    assert (t["trajectories"] == 8).all()


def test_morris_leaves_out_a_trajectory_with_a_missing_value():
    problem = unit_problem(3)
    X = morris_sample.sample(problem, 6, num_levels=4, seed=5)
    Y = np.sin(3 * X[:, 0]) + X[:, 1] ** 2 + X[:, 0] * X[:, 2]
    holed = Y.copy()
    holed[4 * 2 + 1] = np.nan  # a point of trajectory 2 (4 points each)
    keep = np.r_[0:8, 12:24]
    full = morris_indices(problem, X[keep], Y[keep], seed=1)
    t = morris_indices(problem, X, holed, seed=1)
    assert (t["trajectories"] == 5).all()
    pd.testing.assert_frame_equal(t, full)


def test_sobol_recovers_the_g_function_indices_within_their_confidence_intervals():
    a = np.array([0.0, 1.0, 4.5, 9.0, 99.0])  # Saltelli's G-function: x0 decides most, x4 nothing
    problem = unit_problem(len(a))
    X = sobol_sample.sample(problem, 2048, calc_second_order=False, seed=7)
    t = sobol_indices(problem, Sobol_G.evaluate(X, a), seed=7)
    s1, st = Sobol_G.sensitivity_index(a), Sobol_G.total_sensitivity_index(a)
    assert (np.abs(t["S1"] - s1) <= t["S1_conf"]).all(), (t, s1)
    assert (np.abs(t["ST"] - st) <= t["ST_conf"]).all(), (t, st)
    assert list(t.sort_values("ST", ascending=False)["parameter"]) == [f"x{i}" for i in range(5)]


def test_sobol_recovers_the_ishigami_indices_within_their_confidence_intervals():
    problem = {"num_vars": 3, "names": ["x1", "x2", "x3"], "bounds": [[-math.pi, math.pi]] * 3}
    X = sobol_sample.sample(problem, 4096, calc_second_order=False, seed=11)
    t = sobol_indices(problem, Ishigami.evaluate(X), seed=11)
    a, b = 7.0, 0.1  # the analytic variances (Ishigami and Homma 1990)
    v1 = 0.5 * (1 + b * math.pi**4 / 5) ** 2
    v2 = a**2 / 8
    v13 = b**2 * math.pi**8 / 18 - b**2 * math.pi**8 / 50
    v = v1 + v2 + v13
    s1, st = np.array([v1, v2, 0]) / v, np.array([v1 + v13, v2, v13]) / v
    assert (np.abs(t["S1"] - s1) <= t["S1_conf"]).all(), (t, s1)
    assert (np.abs(t["ST"] - st) <= t["ST_conf"]).all(), (t, st)


def test_noise_share_and_floor_from_the_replicates_standard_error():
    problem = unit_problem(2)
    X = morris_sample.sample(problem, 4, num_levels=4, seed=1)
    Y = X[:, 0]
    se = np.full(len(Y), 0.03)
    t = morris_indices(problem, X, Y, levels=4, se=se)
    # 2 SE / sqrt(pi) per Morris step (2/3 of the range at 4 levels)
    assert t["noise_floor"].iloc[0] == pytest.approx(2 * 0.03 / math.sqrt(math.pi) / (2 / 3))
    Xs = sobol_sample.sample(problem, 64, calc_second_order=False, seed=1)
    Ys = Xs[:, 0]
    ts = sobol_indices(problem, Ys, se=np.full(len(Ys), 0.1))
    assert ts["noise_share"].iloc[0] == pytest.approx(0.01 / np.var(Ys))


def test_without_a_seed_the_indices_are_those_of_a_default_design():
    # a notebook that analyses the runs of a default `fleet sensitivity` gets its intervals
    from batch.sensitivity import Design

    default = Design.__dataclass_fields__["sample_seed"].default
    problem = unit_problem(2)
    X = morris_sample.sample(problem, 6, num_levels=4, seed=1)
    Y = X[:, 0] ** 2 + 0.5 * X[:, 1]
    pd.testing.assert_frame_equal(morris_indices(problem, X, Y),
                                  morris_indices(problem, X, Y, seed=default))
    assert not morris_indices(problem, X, Y).equals(morris_indices(problem, X, Y, seed=default + 1))
    Ys = Ishigami.evaluate(sobol_sample.sample(unit_problem(3), 64, calc_second_order=False,
                                               seed=1))
    pd.testing.assert_frame_equal(sobol_indices(unit_problem(3), Ys),
                                  sobol_indices(unit_problem(3), Ys, seed=default))


def test_point_values_over_the_replicates_on_a_hand_made_table():
    runs = pd.DataFrame({"n_robots": [8] * 6, "point": [0, 0, 0, 1, 1, 1],
                         "lost_ratio": [0.1, 0.3, 0.2, 0.0, 0.5, 0.4],
                         "stalled_share": [0.0, 0.3, 0.3, 0.2, 0.2, 0.2]})
    design = {"groups": ["n_robots"], "outputs": ["g_e", "lost_ratio_spread", "stalled_share"],
              "unit_sample": [[0.0], [1.0], [0.5]], "seeds": [1, 2, 3]}
    v = point_values(runs, design).set_index("point")
    assert v.loc[0, "g_e"] == pytest.approx(0.2) and v.loc[1, "g_e"] == pytest.approx(0.3)
    assert v.loc[0, "lost_ratio_spread"] == pytest.approx(0.2)
    assert v.loc[1, "lost_ratio_spread"] == pytest.approx(0.5)
    assert v.loc[0, "stalled_share"] == pytest.approx(0.2)
    assert v.loc[1, "stalled_share_se"] == pytest.approx(0, abs=1e-15)
    assert v.loc[0, "g_e_se"] == pytest.approx(0.1 / math.sqrt(3))
    assert math.isnan(v.loc[2, "g_e"])  # a point without runs (they failed) has no value


# -- the unit cube -> parameter values ---------------------------------------------------------------
def test_whole_numbers_booleans_and_choices_take_each_value_equally_often():
    u = (np.arange(6000) + 0.5) / 6000
    ints = Range("n_eng_max", "int", 1.0, 3.0)
    assert sorted(set(map(ints.value, u))) == [1, 2, 3]
    assert [sum(ints.value(x) == k for x in u) for k in (1, 2, 3)] == [2000, 2000, 2000]
    assert ints.value(0.0) == 1 and ints.value(1.0) == 3  # the closed ends stay in bounds
    flag = parse_range("corridor_rule", [False, True], "t")
    assert (flag.value(0.0), flag.value(0.49), flag.value(0.5), flag.value(1.0)) == \
        (False, False, True, True)
    choice = parse_range("contact", ["rigid", "none"], "t")
    assert (choice.value(0.2), choice.value(0.7), choice.value(1.0)) == ("rigid", "none", "none")
    real = parse_range("k_a", [30.0, 200.0], "t")
    assert (real.value(0.0), real.value(1.0), real.value(0.5)) == (30.0, 200.0, 115.0)


@given(low=st.integers(-50, 50), width=st.integers(1, 40),
       us=st.lists(st.floats(0, 1), min_size=2, max_size=30))
def test_whole_numbers_stay_in_bounds_and_never_decrease_with_u(low, width, us):
    r = Range("x", "int", float(low), float(low + width))
    values = [r.value(u) for u in sorted(us)]
    assert all(isinstance(v, int) and low <= v <= low + width for v in values)
    assert values == sorted(values)


@given(low=st.floats(-1e3, 1e3), width=st.floats(1e-3, 1e3), u=st.floats(0, 1),
       k=st.integers(2, 6))
def test_numbers_and_choices_stay_in_their_range(low, width, u, k):
    x = Range("x", "float", low, low + width).value(u)
    assert low - 1e-9 <= x <= low + width + 1e-9
    choices = tuple(f"c{i}" for i in range(k))
    assert Range("c", "choice", choices=choices).value(u) in choices


def test_a_design_samples_the_stated_grid_with_its_seeds():
    design = design_from_dict({
        "method": "morris", "samples": 3, "levels": 4, "sample_seed": 5, "robots": [8, 12],
        "rule": "both", "seeds": [4, 9], "duration": 20,
        "parameters": {"k_a": [30.0, 200.0], "n_eng_max": [1, 2]}})
    exp = design.experiment()
    runs = exp.runs()
    assert len(runs) == 3 * 3 * 2 * 2 * 2 == design.runs_needed()
    assert {r.seed for r in runs} == {4, 9}
    assert {r.params["n_robots"] for r in runs} == {8, 12}
    assert {r.params["n_eng_max"] for r in runs} <= {1, 2}
    assert {r.point for r in runs} == set(range(9))
    # the same design gives the same sample (SALib's sampler is seeded)
    assert design_from_dict({**design_as_dict(design)}).experiment().to_json() == exp.to_json()


def design_as_dict(d):
    return {"method": d.method, "samples": d.samples, "levels": d.levels,
            "sample_seed": d.sample_seed, "robots": d.robots, "rule": "both", "seeds": d.seeds,
            "duration": d.duration,
            "parameters": {r.name: [r.low, r.high] if r.kind == "float" else [int(r.low), int(r.high)]
                           for r in d.ranges}}


def test_design_errors_name_the_problem_in_python_too():
    with pytest.raises(ConfigError, match="unknown key 'sample'"):
        design_from_dict({"sample": 3})


@pytest.mark.parametrize("text,message", BAD, ids=[m[:40] for _, m in BAD])
def test_bad_designs_are_refused_before_sampling_runs(tmp_path, text, message):
    path = tmp_path / "d.toml"
    path.write_text(text)
    with pytest.raises((ConfigError, SensitivityError)) as err:
        design = read_design(path)
        check_outputs(design.outputs, METRICS, len(design.seeds))
        design.experiment()
    assert message in str(err.value)


def test_the_summary_ranks_in_words_and_names_noise_and_no_effect():
    design = {"name": "t", "method": "morris", "groups": ["n_robots"], "outputs": ["g_e"],
              "parameters": [{"name": n} for n in ("a", "b", "c", "d")], "samples": 10,
              "unit_sample": [[0] * 4] * 50, "seeds": [1, 2]}
    t = pd.DataFrame({"output": "g_e", "n_robots": 16, "method": "morris",
                      "parameter": ["a", "b", "c", "d"], "trajectories": 10,
                      "mu_star": [0.02, 0.30, 0.0, 0.05], "mu_star_conf": [0.01, 0.05, 0.0, 0.06],
                      "sigma": [0.01, 0.2, 0.0, 0.04], "mu": [0.0] * 4, "noise_floor": 0.03})
    text = summary_markdown(t, design)
    line = next(x for x in text.splitlines() if x.startswith("- **16 robots**"))
    assert line.startswith("- **16 robots**: decided by b (0.3 ± 0.05")  # a: below the floor
    assert "noise floor 0.03" in line
    assert "more trajectories would rank them): d (0.05 ± 0.06)." in line  # within its interval
    assert "Below the noise floor: a." in line
    assert "No effect at all (mu* = 0): c." in line
    assert "Parameters that decide none of them in these ranges" in text and "a, c, d." in text


def test_the_ranking_table_names_the_top_parameters_and_pads_the_rest():
    """One row per output and group: the parameters with mu* > 0, highest first, with their
    half-widths; "–" for the places left, "(all 0)" in the first when no parameter has an effect."""
    design = {"method": "morris", "groups": ["n_robots"], "outputs": ["g_e"]}
    t = pd.DataFrame({"output": "g_e", "n_robots": [16, 16, 32, 32], "parameter": ["a", "b"] * 2,
                      "mu_star": [0.3, 0.0, 0.0, 0.0], "mu_star_conf": [0.05, 0.0, 0.0, 0.0],
                      "noise_floor": 0.03})
    assert ranking_markdown(t, design) == (
        "| output | n_robots | #1 | #2 | #3 | noise floor |\n"
        "|---|---|---|---|---|---|\n"
        "| g_e | 16 | a 0.3 ± 0.05 | – | – | 0.03 |\n"
        "| g_e | 32 | (all 0) | – | – | 0.03 |\n")


def test_the_summary_says_how_many_trajectories_are_complete():
    design = {"name": "t", "method": "morris", "groups": [], "outputs": ["g_e"],
              "parameters": [{"name": "a"}], "samples": 10, "unit_sample": [[0]] * 20,
              "seeds": [1, 2]}
    t = pd.DataFrame({"output": "g_e", "method": "morris", "parameter": ["a"], "trajectories": 8,
                      "mu_star": [0.2], "mu_star_conf": [0.01], "sigma": [0.1], "mu": [0.0],
                      "noise_floor": 0.03})
    assert "(8 of 10 trajectories complete.)" in summary_markdown(t, design)
    assert "trajectories complete" not in summary_markdown(t.assign(trajectories=10), design)


def test_a_design_keeps_its_confidence_level_and_names_the_methods_it_allows():
    data = {"method": "morris", "samples": 2, "seeds": [1], "parameters": {"k_a": [30.0, 200.0]}}
    assert design_from_dict(data).confidence == 0.95
    assert design_from_dict({**data, "confidence": 0.9}).confidence == 0.9
    with pytest.raises(ConfigError, match=r"not a method SALib offers here \(allowed: morris, "
                                          r"sobol\)"):
        design_from_dict({**data, "method": "bogus"})


def test_a_design_keeps_its_duration_and_quick_renames_it():
    data = {"name": "d", "method": "morris", "samples": 2, "seeds": [1], "duration": 20,
            "out": "results/d", "parameters": {"k_a": [30.0, 200.0]},
            "quick": {"samples": 1, "parameters": {"k_a": [30.0, 40.0]}}}
    full = design_from_dict(data)
    assert {r.params["duration"] for r in full.experiment().runs()} == {20.0}
    quick = design_from_dict(data, quick=True)
    assert (quick.name, quick.out, quick.samples) == ("d_quick", "results/d_quick", 1)
    assert (quick.ranges[0].low, quick.ranges[0].high) == (30.0, 40.0)
    assert full.ranges[0].to_json() == {"name": "k_a", "kind": "float", "low": 30.0, "high": 200.0}
    flag = parse_range("corridor_rule", [False, True], "t").to_json()
    assert flag == {"name": "corridor_rule", "kind": "bool", "choices": [False, True]}
    with pytest.raises(ConfigError, match="seeds = \\[1, 2, 3\\]"):
        design_from_dict({k: v for k, v in data.items() if k != "seeds"})


def fake_folder(tmp_path, method):
    """A results folder whose 'runs' come from a known function of the unit sample: the lost ratio
    is 0.3 u0 + 0.1 u1 (u2 has no effect), the same for both replicates and both fleet sizes."""
    import json

    from batch.sensitivity import write_design

    design = design_from_dict({
        "name": "fake", "method": method, "samples": 4 if method == "morris" else 64,
        "sample_seed": 3, "robots": [8, 12], "seeds": [1, 2], "duration": 10,
        "outputs": ["g_e", "lost_ratio_spread", "items_lost"],
        "parameters": {"k_a": [30.0, 200.0], "c_ua": [5.0, 20.0], "c_ic": [5.0, 20.0]}})
    unit = design.unit_sample()
    rows = []
    for n in (8, 12):
        for point, u in enumerate(unit):
            for r, s in enumerate(design.seeds):
                lost = 0.3 * u[0] + 0.1 * u[1]
                rows.append({"run_id": len(rows), "n_robots": n, "corridor_rule": True,
                             "point": point, "replicate": r, "seed": s, "lost_ratio": lost,
                             "items_lost": 10 * lost})
    tmp_path.mkdir(exist_ok=True)
    pd.DataFrame(rows).to_parquet(tmp_path / "runs.parquet")
    write_design(design, unit, tmp_path)
    return json.loads((tmp_path / "sensitivity.json").read_text())


def test_the_report_of_a_folder_with_known_effects(tmp_path):
    from analysis.sensitivity import write_report

    fake_folder(tmp_path, "morris")
    result = write_report(tmp_path)
    t = pd.read_csv(tmp_path / "indices.csv")
    assert result["complete"] and len(t) == 3 * 2 * 3  # outputs x fleet sizes x parameters
    g = t[(t.output == "g_e") & (t.n_robots == 8)].set_index("parameter")
    np.testing.assert_allclose(g["mu_star"], [0.3, 0.1, 0.0], atol=1e-12)
    assert (g["noise_floor"] == 0).all()  # identical replicates: no noise
    items = t[(t.output == "items_lost") & (t.n_robots == 12)].set_index("parameter")
    np.testing.assert_allclose(items["mu_star"], [3.0, 1.0, 0.0], atol=1e-12)
    spread = t[t.output == "lost_ratio_spread"]
    assert (spread["mu_star"] == 0).all()  # replicates agree: no spread anywhere
    text = (tmp_path / "summary.md").read_text()
    assert text.startswith("# Sensitivity: fake (morris)\n")
    assert "mu* is the mean absolute elementary effect" in text
    assert "- **8 robots**: decided by k_a (0.3 ± " in text and "then c_ua (0.1 ± " in text
    assert "Parameters that decide at least one output" in text and "k_a (4), c_ua (4)" in text
    assert "No effect at all (mu* = 0): c_ic." in text
    assert result["figures"] == [tmp_path / "sensitivity.png", tmp_path / "sensitivity.svg"]
    assert (tmp_path / "sensitivity.png").stat().st_size > 20_000
    assert (tmp_path / "sensitivity.svg").read_text().startswith("<?xml")


def test_the_sobol_report_says_how_wide_and_how_noisy(tmp_path):
    from analysis.sensitivity import write_report

    fake_folder(tmp_path, "sobol")
    write_report(tmp_path)
    t = pd.read_csv(tmp_path / "indices.csv")
    g = t[(t.output == "g_e") & (t.n_robots == 8)].set_index("parameter")
    # 0.3 u0 + 0.1 u1, u uniform: S1 = ST = 0.9 and 0.1 for the two, 0 for the third
    np.testing.assert_allclose(g["S1"], [0.9, 0.1, 0.0], atol=0.06)
    np.testing.assert_allclose(g["ST"], [0.9, 0.1, 0.0], atol=0.06)
    assert (g["noise_share"] == 0).all()
    text = (tmp_path / "summary.md").read_text()
    assert text.startswith("# Sensitivity: fake (sobol)\n")
    assert "- **8 robots**: decided by k_a (ST 0.9" in text and "noise share 0)" in text
    design = {"name": "w", "method": "sobol", "groups": [], "outputs": ["g_e"],
              "parameters": [{"name": "a"}, {"name": "b"}], "unit_sample": [[0, 0]] * 8,
              "seeds": [1, 2]}
    wide = pd.DataFrame({"output": "g_e", "method": "sobol", "parameter": ["a", "b"],
                         "S1": [0.5, 0.1], "S1_conf": [0.3, 0.05], "ST": [0.6, 0.1],
                         "ST_conf": [0.3, 0.04], "noise_share": 0.2, "points_missing": 0})
    line = next(x for x in summary_markdown(wide, design).splitlines() if x.startswith("- **all"))
    assert "noise share 0.2)" in line and "The intervals are wide (up to ± 0.3)" in line
    narrow = wide.assign(ST_conf=[0.09, 0.04])
    assert "intervals are wide" not in summary_markdown(narrow, design)
    assert "impossible for converged" not in summary_markdown(narrow, design)
    diverged = summary_markdown(wide.assign(ST=[1.7, 0.2], ST_conf=[300.0, 200.0]), design)
    assert "no parameter has ST above both 0.05 and its half-width" in diverged
    assert "An ST above 1 (impossible for converged estimates)" in diverged


def test_the_figure_names_the_top_parameters_in_small_type_over_hairline_error_bars(tmp_path):
    from analysis.sensitivity import draw, indices

    design = fake_folder(tmp_path, "morris")
    fig = draw(indices(tmp_path), design, label_top=1)
    ax = fig.axes[0]  # g_e at 8 robots: k_a has the largest mu*
    assert ax.get_title() == "g_e: 8 robots"
    assert [t.get_text() for t in ax.texts] == ["k_a"]
    fig = draw(indices(tmp_path), design)
    ax = fig.axes[0]
    assert [t.get_text() for t in ax.texts] == ["k_a", "c_ua"]  # c_ic has mu* = 0: not named
    assert max(t.get_fontsize() for t in ax.texts) < ax.xaxis.label.get_fontsize()
    bars = [w for c in ax.collections for w in c.get_linewidths()]
    assert bars and max(bars) < 1.0  # the confidence bars are hairlines: points stay readable
    sobol = fake_folder(tmp_path / "s", "sobol")
    fig = draw(indices(tmp_path / "s"), sobol)
    ax = fig.axes[0]
    assert [t.get_text() for t in ax.get_xticklabels()] == ["k_a", "c_ua", "c_ic"]  # by ST
    bars = [w for c in ax.collections for w in c.get_linewidths()]
    assert len(ax.collections) == 2 and max(bars) < 1.0  # S1's and ST's


def test_the_analysis_reads_the_design_file_the_sweep_writes():
    from analysis import sensitivity as analysis
    from batch import sensitivity as batch

    assert analysis.DESIGN_FILE == batch.DESIGN_FILE == "sensitivity.json"


def test_a_folder_without_its_runs_is_refused_with_the_reason(tmp_path):
    from analysis.sensitivity import load

    with pytest.raises(SensitivityError, match="no sensitivity.json"):
        load(tmp_path)
    fake_folder(tmp_path, "morris")
    (tmp_path / "runs.parquet").unlink()
    with pytest.raises(SensitivityError, match="no runs.parquet: the runs have not completed"):
        load(tmp_path)
