"""The studies beyond the paper (``fleet study``, docs/studies.md): from the results folder of one
study, a tidy table, figures and a ``summary.md`` that answers the study's question in numbers taken
from the table.

* ``policies``: would smarter allocation save robots? g_e against fleet size under the paper's
  local rule and the central ``greedy`` and ``assignment`` allocators, at each load (a mean gap
  between items, ``arrival_mean``, and its standard deviation, ``arrival_sd``);
* ``failures``: what if robots break? g_e against the failure rate, per fleet size and way of
  failing (``stop``: the robot stays where it broke, an obstacle; ``remove``: it is taken away);
* ``capacity``: how many robots for my belt? the smallest fleet for g_e <= 1 % and <= 5 % at each
  arrival rate (a Poisson stream) and belt speed;
* ``camera``: what does a real camera cost? g_e of the closed loop (the controller fed by a camera,
  ``control/camera.py``) as the camera gets worse one way at a time: tracking noise (with and
  without the controller's grip margin), latency, detection drops, a slower camera.

Definitions, the same in every table and sentence:

* g_e is Eq. 9, the mean lost ratio over the replicates (``analysis.metrics.global_evaluation``).
* The *smallest fleet* for a threshold t is the smallest fleet size tried whose g_e <= t (compared
  up to ``EDGE``, as the report's findings). A curve may dip below t and rise over it again at
  larger fleets (the crowding of Fig. 4 beyond 30 robots): the smallest fleet is still the first
  size at or below t, and the first larger size over t again is reported beside it (``above_again``)
  so that a closing window is not hidden. When no size reaches t the smallest fleet is missing
  (NaN in the CSV files, "none up to N" in the text, N the largest fleet tried).
* Its *replicate spread*: replicate r of every configuration has the same seed (common random
  numbers), so each replicate has a curve of its own, lost ratio against fleet size. Its smallest
  fleet is found the same way, and the spread is the min and max over the replicates. A replicate
  that never reaches t makes the max missing (more than the largest fleet tried) and is counted in
  ``unreached``.
* Two results differ *beyond the replicate spread* only when their min–max ranges over the
  replicates do not overlap; otherwise the text says the difference is within the spread.

The modules, from the bottom up: ``registry`` (the studies and their questions), ``loading`` (a
results folder's runs), ``sizing`` (smallest fleets and their spread), ``text``, ``markdown`` and
``plots`` (the helpers of the sentences, tables and figures), one module per study (``camera``,
``failures``, ``capacity``, ``policies`` with ``comparison``), ``configurations`` (the table of
g_e per configuration) and ``write`` (the files of a results folder).

Importing this package is light: ``STUDY_NAMES`` is read without pandas or matplotlib (the command
line builds its options from it); the other names below are imported from their modules on first
use.
"""

from analysis.studies.registry import STUDIES

#: the studies of ``fleet study``, in the registry's order
STUDY_NAMES = tuple(STUDIES)

#: the names this package offers and the module each lives in (imported on first use)
_HOMES = {
    "Study": "registry", "THRESHOLDS": "registry",
    "StudyError": "loading", "study_of": "loading", "load_study": "loading",
    "smallest_fleet": "sizing", "above_again": "sizing", "replicate_smallest": "sizing",
    "fleet_sizing": "sizing",
    "policy_comparison": "comparison", "best_of": "comparison",
    "summary_table": "configurations",
    "write_study": "write",
}

__all__ = ["STUDIES", "STUDY_NAMES", *_HOMES]


def __getattr__(name: str):
    if name not in _HOMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    from importlib import import_module

    return getattr(import_module(f"{__name__}.{_HOMES[name]}"), name)


def __dir__() -> list[str]:
    return sorted({*globals(), *_HOMES})
