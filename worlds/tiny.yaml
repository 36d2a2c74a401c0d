# A minutes-free world for tests and quick looks: one scraper at a training and a held-out height,
# one crayon; the default world's hidden effects.
name: tiny
seed: 7
description: smallest world with the default world's hidden effects
tools: {scraper: 1, crayon: 1}
tool_params: {dense_samples: 2048}
episodes:
  scraper: {heights: [0.0, 0.01]}
  crayon: {heights: [0.0]}
hidden_effects:
  - {name: viscoelastic, params: {g: 0.35, tau_r: 0.4}}
  - {name: coupling, params: {w: 0.3, ell: 0.003}}
gain_error: 1.12
calibration: {weights: [0.1, 0.2]}
