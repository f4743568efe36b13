# QLFIS made robust (docs/ablation.md): the printed QLFIS (method=qlfis) with four named departures,
# each an option of QLFISAgent, and nothing else changed (same eqs. (5), (6), (30), (31), (38), (39), gamma, lambda,
# sigma_n, initial sets, K = 0):
#   critic_inputs: state   the critic is a state value V(delta, delta_dot), 9 rules, not Q(s, a): with an
#                          action-value critic the TD error of eq. (5) is uncorrelated with the explored action
#                          once the critic is right, and eq. (31) follows the critic's errors instead.
#   tune_inputs: false     the sets keep their initial centres and widths (eqs. (28)-(29) are not applied): tuned,
#                          the critic's sets wander off (centres at +-40 rad/s, widths of 0.001) and the actor's
#                          rows flip.
#   symmetry: actor        after each update the actor is made odd, u(-delta, -delta_dot) = -u(delta, delta_dot):
#                          the game's mirror symmetry; without it some learners settle on turning one way only.
#   actor_warmup: 5        the actor waits 5 episodes (xi = 0) while the critic learns the initial controller's
#                          value: from a zero critic, the first episodes' TD errors can flip a row of the decision
#                          table at once, the actions saturate, and such a learner never captures (1 of 32 in
#                          case 2 without it).
defaults:
  - base_qlfis_robust
  - _self_

name: qlfis_robust
critic_inputs: state
tune_inputs: false
symmetry: actor
actor_warmup: 5
