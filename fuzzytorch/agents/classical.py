"""The classical strategies as agents that act and never learn (eqs. (17)–(18), (44)–(46))."""

from __future__ import annotations

from dataclasses import dataclass

from torch import Tensor

from fuzzytorch.agents.base import Agent, Policy, State


@dataclass
class ClassicalConfig:
    """``method=classical``: both players play their classical strategies; nothing is trained."""

    name: str = "classical"


class ClassicalAgent(Agent):
    """Plays a fixed strategy ``obs -> steering`` (e.g. :class:`fuzzytorch.games.ClassicalPursuer`) for L learners;
    its state is empty."""

    def __init__(self, strategy: Policy, learners: int) -> None:
        super().__init__(learners)
        self.strategy = strategy

    def act(self, state: State, obs: Tensor, steps: Tensor) -> Tensor:
        return self.strategy(obs)

    def greedy(self, state: State, obs: Tensor) -> Tensor:
        return self.strategy(obs)
