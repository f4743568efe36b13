# Case 3 with the paper's future work (§8): "we will include position as an input to the FLC and then we
# hypothesize that the evader will then learn how and when to turn".  The evader's actor and critic also see the
# distance D (observation index 2), with method.n_mfs sets over [0, distance_range] m (null: 2 d, twice the
# turn distance d = L_p / tan(u_p,max) of eq. (46)).  game.learners=evader: the evader alone, against the
# classical pursuer.
defaults:
  - base_game
  - _self_

name: case3_distance
case: 3
learners: both
distance_input: [evader]
distance_range: null
