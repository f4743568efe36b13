# FACL, fuzzy actor-critic learning (Givigi, Schwartz & Lu 2010), as its authors' later description and code give it:
# actor u(delta, delta_dot), a zero-order TSK (9 rules, QLFIS's initial sets, K = 0); critic V(delta, delta_dot), a
# zero-order TSK of the state value on the same inputs and sets (9 rules, consequents 0).
#   Delta = r + gamma V(s') - V(s), one step, no eligibility trace; V(s') = 0 at capture
#   critic: c_l <- c_l + alpha Delta phi_l(s)                 (consequents only; phi_l: normalised firing strength)
#   actor:  u' = u + n, n ~ N(0, sigma);  w_l <- w_l + beta sign(Delta (u' - u)) phi_l(s)   (consequents only)
# Not known, so set as in the QLFIS paper (§6.2) and QLFIS's readings, each an option (see FACLConfig):
#   gamma = 0.95; sigma = 0.08 (exploration_decay=none); alpha 0.1 -> 0.01 (eq. (38)) and beta 0.01 -> 0.001
#   (eq. (39)), linear in the episode; actor_update=sign (or linear: beta Delta (u' - u)/sigma phi_l);
#   bootstrap_on_truncation=true (the 60 s limit is not terminal); tune_inputs=false (the sets stay fixed).
defaults:
  - base_facl
  - _self_

name: facl
