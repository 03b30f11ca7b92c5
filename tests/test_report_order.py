"""A results folder maps run_ids back to the runs that made them (Fig. 4c replays one)."""

import json

import pytest

from analysis.report import ReportError, run_parameters
from batch.experiment import Experiment
from batch.sweep import ResultsFolder, run_experiment
from model.fleet import FleetModel


def test_stored_experiment_rebuilds_the_same_runs(tmp_path):
    exp = Experiment.from_dict({"name": "x", "sweep": {"n_robots": [4, 8],
                                                       "corridor_rule": [False, True]},
                                "replicates": 2, "duration": 5})
    ResultsFolder(tmp_path, exp).prepare()
    stored = Experiment.from_dict(json.loads((tmp_path / "experiment.json").read_text()))
    assert [s.key() for s in stored.runs()] == [s.key() for s in exp.runs()]


def test_the_report_replays_a_run_with_all_its_parameters_from_the_folder(tmp_path):
    """Fig. 4c replays a run from the results folder alone: the parameters fixed for the whole
    sweep (not columns of runs.parquet) and the seed come with it."""
    exp = Experiment.from_dict({"name": "x", "fixed": {"belt_speed": 0.08, "k_a": 70.0},
                                "sweep": {"n_robots": [4, 6]}, "seeds": [5, 9], "duration": 8})
    runs = run_experiment(exp, tmp_path, processes=1, progress=False)
    assert "belt_speed" not in runs.columns
    for row in runs.itertuples():
        params, seed = run_parameters(tmp_path, row.run_id)
        assert (params["belt_speed"], params["k_a"], params["n_robots"], seed) == \
            (0.08, 70.0, row.n_robots, row.seed)
        replay = FleetModel(rng=seed, **params).run()
        assert (replay["items_collected"], replay["lost_ratio"]) == \
            (row.items_collected, row.lost_ratio)
    assert run_parameters(tmp_path, 99) is None
    (tmp_path / "parts" / "run-000001.json").write_text("{not json")
    with pytest.raises(ReportError, match="run-000001.json: is not a valid run result"):
        run_parameters(tmp_path, 1)
