"""A results folder maps run_ids back to the runs that made them (Fig. 4c replays one)."""

import json

from batch.experiment import Experiment
from batch.sweep import ResultsFolder


def test_stored_experiment_rebuilds_the_same_runs(tmp_path):
    exp = Experiment.from_dict({"name": "x", "sweep": {"n_robots": [4, 8],
                                                       "corridor_rule": [False, True]},
                                "replicates": 2, "duration": 5})
    ResultsFolder(tmp_path, exp).prepare()
    stored = Experiment.from_dict(json.loads((tmp_path / "experiment.json").read_text()))
    assert [s.key() for s in stored.runs()] == [s.key() for s in exp.runs()]
