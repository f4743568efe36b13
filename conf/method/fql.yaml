# FQL, fuzzy Q-learning (Jouffe 1998) for a discrete action space (CartPole-v1's push left / push right): a
# zero-order TSK on the whole observation whose rules each hold one q-value per action.
#   Q(x, a) = sum_i phi_i(x) q[i, a]   (phi: the rules' normalised firing strengths)
#   policy=q (default): epsilon-greedy on Q(x, .), V(x) = max_a Q(x, a)
#   policy=vote (Jouffe's): each rule picks its own epsilon-greedy action, the global action is their
#     firing-weighted vote, V(x) = sum_i phi_i(x) max_j q[i, j]
#   Delta = r + gamma V(x') - Q(x, a)   (V(x') = 0 where the game terminated; a time limit bootstraps)
#   e <- gamma lambda e + phi(x) at [., a];  q <- q + alpha Delta e   (traces reset at each episode start)
# Input sets: n_mfs Gaussian sets per observation input over the observation space's ranges (its typical
# ranges where Gymnasium's bounds are infinite); q-values start optimistic at 1 / (1 - gamma).
# alpha and epsilon: linear over the episodes from *_start (episode 1) to *_end (the last).
# symmetry=q (game=cartpole's default): Q(x, a) = Q(-x, A-1-a), the q-values tied under the game's mirror (which
# must flip every observation and reverse the actions; refused on a game without a mirror).
defaults:
  - base_fql
  - _self_

name: fql
