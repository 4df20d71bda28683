"""The 2019 human-human trials: import, trial format, replay verification, subtask annotation."""

from mesh.data.trials import Trial, find_trial, load_trials

__all__ = ["Trial", "load_trials", "find_trial"]
