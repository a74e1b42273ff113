"""Tuning a controller's design constants (``arftc tune``) on Optuna, and scoring them.

* :mod:`.spec` -- the tuning file (search space, training and held-out test draws, objective);
* :mod:`.objective` -- one run of a trial's constants, scored, and the aggregate;
* :mod:`.study` -- the resumable, parallel study and its outputs.
"""

from .objective import RunScore, aggregate, evaluate_run
from .spec import TuneSpec, load_tune_spec, tune_spec_from_dict
from .study import TuneError, TuneResult, best_scenario_doc, evaluate_constants, run_tune

__all__ = [
    "RunScore",
    "TuneError",
    "TuneResult",
    "TuneSpec",
    "aggregate",
    "best_scenario_doc",
    "evaluate_constants",
    "evaluate_run",
    "load_tune_spec",
    "run_tune",
    "tune_spec_from_dict",
]
