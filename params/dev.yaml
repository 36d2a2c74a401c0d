# The benchmark's development copy: params/bench.yaml (its header says what was chosen here) with the paper-gap
# world drawn at another world seed (its tools, episodes, table heights and rig errors; the same physics and
# effects). Choices are tuned here and only
# measured on params/bench.yaml (docs/benchmark.md); no table reports this copy. `scf run --params params/dev.yaml`.
seed: 0
tools:
  per_category: 12
  points: 256
  dense_samples: 8192
  grasp_fraction: 0.6
  density:
    scraper: 1800.0
    crayon: 1000.0
    peeler: 2200.0
  scraper:
    handle_length: [0.08, 0.12]
    handle_width: [0.012, 0.02]
    handle_thickness: [0.008, 0.014]
    blade_width: [0.04, 0.09]
    blade_height: [0.03, 0.06]
    blade_thickness: [0.0015, 0.003]
    edge_height: [0.003, 0.006]
  crayon:
    body_length: [0.06, 0.09]
    radius: [0.004, 0.006]
    tip_length: [0.008, 0.015]
    tip_radius_ratio: [0.2, 0.4]
    tip_offset_ratio: [0.0, 0.5]
  peeler:
    handle_length: [0.08, 0.11]
    handle_radius: [0.006, 0.009]
    arm_length: [0.025, 0.04]
    arm_spread: [20.0, 35.0]
    blade_height: [0.008, 0.012]
    blade_thickness: [0.001, 0.002]
scene:
  physics_hz: 240.0
  record_hz: 30.0
  substeps: 4
  gravity: 9.81
  friction: 0.5
  spinning_friction: 0.0001
  rolling_friction: 1e-05
  restitution: 0.0
  solver_iterations: 50
  collision_margin: 0.0001
  link_mass: 1e-06
  hand_mass: 1.0
  hand_inertia: 0.01
  compensate_tool_weight: false
  damping_ratio: 1.0
  coupling: implicit
  contact_distance: 0.0001
  settle_initial: true
  max_delta_translation: 0.02
  max_delta_rotation: 1.0
  ranges:
    kp_trans: [300.0, 800.0]
    kp_rot: [20.0, 60.0]
    pad_stiffness: [1400.0, 1500.0]
    pad_damping: [1.5, 2.5]
    normal_ratio: [3.0, 5.0]
    preload: [2.0, 5.0]
    grasp_offset: [-0.005, 0.005]
    grasp_rotation: [-0.05, 0.05]
    centre_xy: [-0.05, 0.05]
    heading: [-3.141592653589793, 3.141592653589793]
    peel_heading_jitter: [-0.15, 0.15]
    tilt_scrape: [0.6, 0.9]
    tilt_draw: [0.15, 0.45]
    tilt_peel: [0.6, 0.9]
    press_depth: [0.002, 0.006]
    stroke_scrape: [0.04, 0.08]
    stroke_draw: [0.02, 0.04]
    stroke_peel: [0.04, 0.07]
    stroke_speed: [0.03, 0.06]
    approach_height: [0.015, 0.03]
    lift_height: [0.02, 0.04]
episodes:
  per_tool: 2
  table_heights: [0.0, 0.02, 0.04]
  held_out_heights: [0.01, 0.03]
  scraper_hover: [0.004, 0.01]
sensor:
  filters:
    spatial_sigma: 0.25
    savgol_window: 7
    savgol_order: 1
    phase_smoothing: true
  effects: []
  plugins: []
label_prob:
  k: 1.7
  half_gap: 0.005
  frames_per_call: 4096
  touch_gate: true
label_force:
  lambda_dist: 50.0
  d_thresh: -0.005
  percentile: 98.0
  frames_per_call: 4096
measure:
  source: world
  world: paper-gap
  path:
  world_seed: 777001
calibrate:
  force_only: true
  settle_fraction: 0.5
label_real:
  eps: 0.005
  noise_frames: 10
  noise_k: 8.0
  gate: wrench
  lam: 0.001
  socp_eps: 0.001
  cone_ratio: 2.0
  max_points: 64
  frames_per_block: 256
  normal_only: true
  spread: true
train:
  device: cpu
  sim:
    frames: 3072
    epochs: 1
    batch: 8
    lr: 0.0005
    translation: 0.1
    rotation_deg: 30.0
    warmup_steps: 8
    average: 0.5
  real:
    frames: 256
    epochs: 16
    batch: 8
    lr: 0.0001
    translation: 0.05
    rotation_deg: 15.0
    warmup_steps: 4
    average: 0.0
  scratch_lr: 0.0005
  scratch_epochs: 4
  rehearsal_frames: 128
  fine_tune_weight: 1.0
  fold_threshold: true
  val_fraction: 0.2
  jitter: 0.001
  tactile_noise: 0.001
  env_points: 512
  env_radius: 0.1
  weight_decay: 0.01
  plateau_patience: 10
  plateau_factor: 0.5
  force_unit: 0.01
  tactile_reference: rest
  tactile_calibration: matrix
  members: 3
  threads: 1
evaluate:
  frames: 128
  bootstrap: 1000
  level: 0.95
  batch: 16
  near_surface_band: 0.005
replay:
  rest_frames: 5
  noise_frames: 10
  noise_k: 3.0
  filters: false
  in_hand_drift: false
diagnose:
  folds: 5
  alpha: 0.05
  min_gain: 0.02
  collinear: 0.9
  close: 0.9
  max_steps: 4
  bins: 8
  max_evals: 40
  bootstrap: 1000
  mu: 1.0
  worst: 3
semantic:
  steps: 400
  batch: 8
  lr: 0.003
  weight_decay: 0.01
  noise: 0.0003
  scale: 0.05
  rotation_deg: 15.0
  partial: 0.5
  flip: 0.5
  held_out: 0.25
  features:
    source: xyz
    path:
  threads: 1
fields:
  variant: aligned
  sim_episodes: 2
  frame_stride: 8
  batch: 16
  threads: 1
crayon_side:
  train_crayons: 3
  train_poses: 24
  trials: 20
  epochs: 60
  batch: 16
  lr: 0.003
  hidden: 32
  noise: 0.0003
  view_tilt_deg: 30.0
  sharp:
    tip_length: [0.018, 0.028]
    tip_radius_ratio: [0.05, 0.15]
    tip_offset_ratio: [0.0, 0.1]
  blunt:
    tip_length: [0.003, 0.006]
    tip_radius_ratio: [0.6, 0.85]
    tip_offset_ratio: [0.0, 0.1]
  threads: 1
