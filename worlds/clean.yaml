# A world the model describes exactly, up to tracking noise: the floor for pseudo-label quality.
name: clean
seed: 20261214
description: noise only
tools: {scraper: 2, crayon: 2, peeler: 1}
episodes:
  scraper: {heights: [0.0, 0.02, 0.04, 0.01, 0.03]}
  crayon: {heights: [0.0, 0.02]}
  peeler: {heights: [0.0]}
gain_error: 1.0
noise: {sigma: 2.0e-5, dropout: 0.0}
observation: {tool_point_noise: 0.0, table_height_error: 0.0}
