# RGFACL, residual-gradient FACL (Awheda & Schwartz 2017), as we read its public text ("residual-gradient value
# iteration tunes the input and output parameters"): FACL's actor and critic (9 rules each) with
#   Delta = r + gamma V(s') - V(s); V(s') = 0 at capture
#   critic: phi <- phi + alpha Delta (dV(s)/dphi - gamma dV(s')/dphi)   centres, widths, consequents (the residual
#           gradient of Delta^2 / 2; the gamma term vanishes at capture)
#   actor:  phi <- phi + beta Delta (u' - u)/sigma du/dphi                centres, widths, consequents
# Choices (see RGFACLConfig), the rest as FACL's defaults (the QLFIS paper's values): gamma = 0.95, sigma = 0.08,
# alpha 0.1 -> 0.01 (eq. (38)), beta 0.01 -> 0.001 (eq. (39)); actor_update=linear (or sign, FACL's form);
# tune_inputs=true (false: consequents only); bootstrap_on_truncation=true.
defaults:
  - base_rgfacl
  - _self_

name: rgfacl
