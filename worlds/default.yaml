# The demo world: two sensor effects the default model lacks (viscoelastic, coupling),
# tracking noise and a camera gain error. `scf run stage diagnose` should find the first two.
name: default
seed: 20261213
description: viscoelastic gel and elastomer coupling, 12 % gain error, tracking noise
tools: {scraper: 2, crayon: 2, peeler: 1}
episodes:
  scraper: {heights: [0.0, 0.02, 0.04, 0.01, 0.03]}   # three training heights, two held out
  crayon: {heights: [0.0, 0.02]}                       # the class unseen in real training
  peeler: {heights: [0.0]}                             # qualitative checks
hidden_effects:
  - {name: viscoelastic, params: {g: 0.35, tau_r: 0.4}}
  - {name: coupling, params: {w: 0.3, ell: 0.003}}
gain_error: 1.12
noise: {sigma: 2.0e-5, dropout: 0.01}
observation: {tool_point_noise: 3.0e-4, table_height_error: 1.0e-3}
