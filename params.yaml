# Default (small) configuration: runs end to end on a 2-core laptop in minutes.
# Every value is spelled out; bounds and units are in schemas/params/ (`scf params check` validates).
seed: 0
tools:
  per_category: 8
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
  scraper_hover:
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
  touch_gate: false
label_force:
  lambda_dist: 50.0
  d_thresh: -0.005
  percentile: 98.0
  frames_per_call: 4096
measure:
  source: world
  world: default
  path:
  world_seed:
calibrate:
  force_only: true
  settle_fraction: 0.5
label_real:
  eps: 0.005
  noise_frames: 10
  noise_k: 3.0
  gate: markers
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
    frames: 1024
    epochs: 1
    batch: 8
    lr: 0.0005
    translation: 0.1
    rotation_deg: 30.0
    warmup_steps: 8
    average: 0.5
  real:
    frames: 128
    epochs: 1
    batch: 8
    lr: 0.0001
    translation: 0.05
    rotation_deg: 15.0
    warmup_steps: 4
    average: 0.0
  scratch_lr: 0.0005
  scratch_epochs: 4
  rehearsal_frames: 128
  fine_tune_weight: 0.5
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
  tactile_calibration: scalar
  tactile_reference: absolute
  geometry:
    rotation_deg: 0.0
    translation: 0.0
    table: 0.0
    one_sided: 0.0
  seed: 0
  data_seed:
  members: 1
  threads: 1
evaluate:
  frames: 32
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
policy:
  tasks: [scrape]
  variants: [scfields, vision-only, sim-only-cf]
  rollout:
    unseen_tools: 4
    table_heights: [0.0125, 0.0375, 0.0625, 0.0875]
    seen_trials: 4
    unseen_trials: 4
  scrape:
    control_hz: 10.0
    steps: 40
    tilt: 0.75
    centre_jitter: 0.02
    start_height: 0.11
    debris_rows: 2
    debris_columns: 3
    debris_size: 0.008
    debris_mass: 0.0003
    debris_friction: 0.4
    lane_width: 0.06
    debris_ahead: 0.012
    row_spacing: 0.012
    line: 0.06
    contact_force: 0.05
    contact_share: 0.9
    grip_friction: 1.0
    target_force: 1.0
    speed: 0.04
    descent: 0.06
    force_gain: 0.5
    edge_stiffness: 80.0
    max_press_step: 0.003
    overshoot: 0.012
    lift: 0.02
  draw:
    episodes: 8
    control_hz: 10.0
    steps: 100
    tilt: 0.3
    start_height: 0.11
    arm: 0.03
    contact_force: 0.05
    band_low: 0.3
    band_high: 2.0
    break_force: 3.5
    trace_radius: 0.002
    path_spacing: 0.001
    success_consistency: 0.9
    grip_friction: 1.0
    target_force: 1.0
    speed: 0.03
    travel_speed: 0.06
    descent: 0.06
    force_gain: 0.5
    tip_stiffness: 300.0
    max_press_step: 0.002
    overshoot: 0.002
    hop: 0.01
    turn_rate: 3.0
    lift: 0.02
  peel:
    episodes: 8
    control_hz: 10.0
    steps: 56
    tilt: 0.7
    start_height: 0.16
    carrot_radius: [0.012, 0.02]
    carrot_taper: [0.5, 0.8]
    carrot_length: [0.14, 0.2]
    yaw_jitter: 0.15
    offset_jitter: 0.01
    stroke: 0.06
    start_along: 0.02
    contact_force: 0.05
    load_force: 0.5
    cut_in_time: 0.3
    success_share: 0.8
    grip_friction: 1.0
    target_force: 1.5
    speed: 0.03
    descent: 0.06
    force_gain: 0.5
    blade_stiffness: 80.0
    max_press_step: 0.003
    lift: 0.02
  demos:
    seen_tools: 4
    episodes: 12
    table_heights: [0.0, 0.025, 0.05, 0.075, 0.1]
    solver_iterations: 10
  diffusion:
    train_timesteps: 100
    inference_steps: 10
    beta_schedule: squaredcos_cap_v2
    prediction_type: sample
    steps: 1000
    batch: 16
    lr: 0.001
    weight_decay: 1e-06
    warmup_steps: 50
    ema_power: 0.75
    ema_max_decay: 0.9999
  network:
    n_obs: 3
    horizon: 16
    n_action: 8
    encoder_dims: [32]
    feature_dim: 32
    down_dims: [32, 64]
    kernel: 5
    groups: 8
    step_embed: 64
  device: cpu
  seed: 0
  threads: 1
