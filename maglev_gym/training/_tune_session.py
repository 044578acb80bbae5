"""A Ray Tune callback that records, in this process, which trials started and which ended
(completed, stopped by the scheduler, or errored) during the current ``fit()``: a trial that
started but did not end, after ``fit()`` returns, means the sweep was interrupted. Imported
only by a sweep (it imports Ray); the state is module-level so that the copy of the callback
that ``Tuner.restore`` unpickles records into it too."""

from __future__ import annotations

from typing import Any

from ray.tune import Callback

SESSION: dict[str, set[str]] = {"started": set(), "ended": set()}


def reset() -> None:
    """Forget the previous ``fit()``'s trials."""
    for ids in SESSION.values():
        ids.clear()


class TrialLedger(Callback):
    """Adds each trial's id to ``SESSION['started']`` and ``SESSION['ended']``."""

    def on_trial_start(self, iteration: int, trials: list[Any], trial: Any, **info: Any) -> None:
        """A trial (new or restored) started running."""
        SESSION["started"].add(trial.trial_id)

    def on_trial_complete(self, iteration: int, trials: list[Any], trial: Any, **info: Any) -> None:
        """A trial finished or was stopped by the scheduler."""
        SESSION["ended"].add(trial.trial_id)

    def on_trial_error(self, iteration: int, trials: list[Any], trial: Any, **info: Any) -> None:
        """A trial failed."""
        SESSION["ended"].add(trial.trial_id)
