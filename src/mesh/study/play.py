"""The rounds of ``mesh play``: a person (or a second agent) with an agent on the study's game loop, kept
in memory only (no participant, no consent, no database).

:class:`PlayGame` is the study's :class:`mesh.study.game.Game` (the same engine, keyboard, agent and
per-step frames) whose rows are not stored, whose partner seat may be played by an agent, and whose
frames carry the agent's belief when asked. :class:`PlayRounds` ticks them on the study's
:class:`mesh.study.game.Scheduler` (:mod:`mesh.study.play_server` serves the page).
"""

from __future__ import annotations

import json
from collections.abc import Callable

import numpy as np

from mesh.env.features import featurize
from mesh.study.agent_files import build_agent
from mesh.study.game import Game, Scheduler
from mesh.study.record import RoundRecord

ROUND = {"kind": "round"}


class PlayGame(Game):
    """One round of ``mesh play``: the agent plays chef ``agent_index``; the other chef is the person at the
    keyboard, or the agent ``partner`` when given (two agents watched). Nothing is stored."""

    def __init__(self, *, round_id: int, layout: str, agent: str, agent_index: int, partner: str | None,
                 n_steps: int, step_s: float, seed: int, send: Callable[[str], None], show_belief: bool,
                 rules: str = "2019"):
        super().__init__(round_id=round_id, participant_id=0, stage_index=0, stage=ROUND, layout=layout, agent=agent,
                         agent_index=agent_index, n_steps=n_steps, step_s=step_s, rules=rules, seed=seed, send=send)
        self.partner = None
        if partner is not None:
            self.partner = build_agent(partner, self.layout, seed=seed + 1)[0]
            self.partner.reset(self.layout, self.human_index)
        self.show_belief = show_belief
        self.belief = self.agent.beliefs() if show_belief else None

    def joint_action(self) -> tuple[np.ndarray, list]:
        if self.partner is None:
            return super().joint_action()
        obs = featurize(self.layout, self.state)
        joint = np.zeros((1, 2), np.int64)
        joint[0, self.agent_index] = int(self.agent.act(self.state, obs)[0])
        joint[0, self.human_index] = int(self.partner.act(self.state, obs)[0])
        self.controls.take_keys()
        return joint, []

    def observe(self, joint: np.ndarray, res) -> list | None:  # noqa: ANN001
        beliefs = super().observe(joint, res)
        if self.partner is not None:
            self.partner.observe(joint, res)
        if self.show_belief:
            self.belief = beliefs
        return beliefs

    def message(self, kind: str = "s", chef: int | None = None) -> str:
        """The study's frame, with ``belief`` (the agent's belief over its partner's strategies) when shown."""
        base = super().message(kind, chef)
        if self.belief is None:
            return base
        values = json.dumps([round(float(v), 4) for v in np.asarray(self.belief)[0]])
        return f'{base[:-1]},"belief":{values}}}'

    # -- nothing is stored ---------------------------------------------------------------------
    def take_rows(self) -> list[dict]:
        self.rows.clear()
        return []

    def summaries(self) -> list[tuple[int, dict]]:
        return []

    def store_abort(self, store) -> None:  # noqa: ANN001
        """A round stopped early is simply dropped."""


class PlayRounds:
    """The rounds being played, ticked by one study :class:`Scheduler` (which stores nothing of them)."""

    def __init__(self, step_s: float, n_steps: int):
        self.step_s = step_s
        self.n_steps = n_steps
        self.scheduler = Scheduler(None, on_finish=self._finished)
        self.next_id = 1

    def start_ticking(self) -> None:
        """Start the scheduler on the running event loop."""
        self.scheduler.start()

    def open(self, layout: str, agent: str, agent_index: int, partner: str | None, show_belief: bool,
             send: Callable[[str], None], seed: int = 0) -> PlayGame:
        """Build a round (its agents: seconds the first time, so call it off the event loop)."""
        round_id, self.next_id = self.next_id, self.next_id + 1
        return PlayGame(round_id=round_id, layout=layout, agent=agent, agent_index=agent_index, partner=partner,
                        n_steps=self.n_steps, step_s=self.step_s, seed=seed * 1_000_003 + round_id, send=send,
                        show_belief=show_belief)

    def warm_up(self, layout: str, agent: str) -> None:
        """Build ``agent`` on ``layout`` and play one step (the engine compiled, the libraries read), unsent."""
        game = self.open(layout, agent, 1, None, True, send=lambda _msg: None)
        game.tick(0.0)

    def begin(self, game: PlayGame, delay_s: float) -> None:
        """Tick ``game`` from ``delay_s`` seconds on (on the event loop)."""
        self.scheduler.add(game, delay_s)

    def stop(self, game: RoundRecord | None) -> None:
        """Stop ``game`` if it is still running."""
        if game is not None and not game.finished:
            self.scheduler.cancel(game)

    def _finished(self, game: RoundRecord) -> None:
        game.send(json.dumps({"type": "done", "soups": int(game.soups), "score": float(game.score)}))


__all__ = ["PlayGame", "PlayRounds"]
