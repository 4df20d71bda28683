"""Strategy recognition (MESH §IV-A): which collaborative strategy each team used.

Team subtask sequences over a (player, subtask) alphabet → one categorical HMM per layout
(Baum–Welch, random restarts) → Viterbi paths → trimmed representation → K-means, with the
(hidden states N, clusters K) pair chosen by silhouette score. See ``docs/strategies.md``.
"""

from mesh.strategy.alphabet import PAPER_SUBTASKS, Alphabet
from mesh.strategy.artefacts import load_assignments, load_result
from mesh.strategy.errors import StrategyError
from mesh.strategy.pipeline import Settings, recognise_layout
from mesh.strategy.recogniser import StrategyRecogniser
from mesh.strategy.sequences import TeamSequences, sequences_from_table
from mesh.strategy.userdata import read_events

__all__ = [
    "PAPER_SUBTASKS",
    "Alphabet",
    "Settings",
    "StrategyError",
    "StrategyRecogniser",
    "TeamSequences",
    "load_assignments",
    "load_result",
    "read_events",
    "recognise_layout",
    "sequences_from_table",
]
