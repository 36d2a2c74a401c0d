# The benchmark world of the paper's sim-to-real gap (docs/paper-gap.md gives the physical argument for
# every value, and the log of every later change with its reason). Part of its gap is library sensor
# effects that `diagnose` can find (viscoelastic, coupling, an anisotropic rotated gain); part is not: the
# rig's geometry (pose error, unrecorded slip, one-sided scans, table height) and sensor errors no library
# effect models (per-pad gain, vignetting, a depth baseline, tracking outliers), and pads unlike the sim's.
name: paper-gap
seed: 20261218
description: >-
  paper-scale sim-to-real gap: gel effects, anisotropic rotated camera gain, per-pad gain and vignetting,
  depth baseline, tracking outliers, tool-pose error and slip, one-sided occluded scans, table-height error,
  softer pads at a higher preload, scraper strokes that lift and hover
tools: {scraper: 3, crayon: 3, peeler: 1}
episodes:
  scraper: {heights: [0.0, 0.02, 0.04, 0.01, 0.03], hover: [0.006, 0.012]}
  crayon: {heights: [0.0, 0.02]}
  peeler: {heights: [0.0]}
hidden_effects:
  - {name: viscoelastic, params: {g: 0.35, tau_r: 0.4}}
  - {name: coupling, params: {w: 0.3, ell: 0.003}}
  - {name: gain, params: {s_x: 1.15, s_y: 0.9, s_z: 1.5, theta: 0.1}}
gain_error: 1.12
noise: {sigma: 3.0e-5, dropout: 0.01}
observation: {tool_point_noise: 5.0e-4, table_height_error: 2.0e-3}
scene:
  ranges:
    pad_stiffness: [1100.0, 1300.0]
    pad_damping: [3.0, 5.0]
    normal_ratio: [5.0, 7.0]
    preload: [5.0, 8.0]
rig:
  pose: {translation: 1.0e-3, rotation: 0.009, slip_translation: 2.5e-4, slip_rotation: 0.005}
  scan: {one_sided: true, elevation: 0.5, finger_radius: 0.012}
  sensor: {pad_gain: [1.0, 0.7], shading: 0.3, depth_offset: 1.5e-4, outlier_rate: 0.005, outlier_size: 3.0e-4}
