"""RGFACL: residual-gradient fuzzy actor–critic learning (Awheda & Schwartz, Int. J. Fuzzy Systems, 2017), as we
read it.

Its public text gives: residual-gradient value iteration tunes the input **and** output parameters of the function
approximators, on three pursuit–evasion games, and is reported to converge faster than FACL and QLFIS.  Our
reading, FACL's (:mod:`fuzzytorch.agents.facl`) with two changes:

- the critic ``V(δ, δ̇)`` descends the true gradient of ``½Δ²``, through ``V(s')`` as well (the residual
  gradient), and tunes centres, widths and consequents::

      Δ = r + γ V(s') − V(s),   φ ← φ + α Δ (∂V(s)/∂φ − γ ∂V(s')/∂φ)      (V(s') and its term are 0 at capture)

  the term ``− γ ∂V(s')/∂φ`` is the whole difference from FACL's semi-gradient (``tune_inputs=true``);
- the actor tunes centres, widths and consequents by ``φ ← φ + β Δ (u' − u)/σ ∂u/∂φ`` (QLFIS's eq. (31) form;
  option ``actor_update=sign``: FACL's ``β sign(Δ (u' − u)) ∂u/∂φ``).

Both gradients are the TSK layer's closed forms (eqs. (25), (28), (29)); γ, σ, α, β and their schedules are
FACL's defaults (the QLFIS paper's values).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from fuzzytorch.agents.base import State, Transition
from fuzzytorch.agents.facl import FACLAgent, FACLConfig


@dataclass
class RGFACLConfig(FACLConfig):
    """RGFACL hyper-parameters: :class:`~fuzzytorch.agents.facl.FACLConfig`'s, with RGFACL's defaults where our
    reading differs (every value the source does not give is FACL's default, i.e. the QLFIS paper's):

    Attributes:
        actor_update: "linear" (``β Δ (u' − u)/σ ∂u/∂φ``, our reading) or "sign" (FACL's).
        tune_inputs: True: centres, widths and consequents of both systems ("input and output parameters");
            False: consequents only (the residual gradient on FACL's parameters).
        (the others): as in :class:`~fuzzytorch.agents.facl.FACLConfig`.
    """

    name: str = "rgfacl"
    actor_update: str = "linear"
    tune_inputs: bool = True


class RGFACLAgent(FACLAgent):
    """RGFACL: FACL whose critic follows the residual gradient of ``½Δ²``; the state, protocol and actor are FACL's.

    Args: as :class:`~fuzzytorch.agents.facl.FACLAgent` (``cfg`` an :class:`RGFACLConfig`).
    """

    def critic_step(self, critic: State, t: Transition) -> tuple[Tensor, State]:
        """``Δ`` and the residual-gradient direction ``∂V(s)/∂φ − γ ∂V(s')/∂φ`` (``−∂(½Δ²)/∂φ / Δ``), with the
        ``γ`` term 0 where the TD error takes ``V(s') = 0`` (capture, :meth:`terminal`)."""
        value, grads = self.critic.output_and_gradients(self.inputs(t.obs), critic)
        next_value, next_grads = self.critic.output_and_gradients(self.inputs(t.next_obs), critic)
        td_error = self.td_target(t, next_value) - value
        discount = torch.where(self.terminal(t), torch.zeros_like(value), torch.full_like(value, self.cfg.gamma))
        direction = {}
        for name in self.critic_trained:
            gamma = discount.view(-1, *([1] * (grads[name].dim() - 1)))
            direction[name] = grads[name] - gamma * next_grads[name]  # the residual gradient
        return td_error, direction
