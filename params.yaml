# Default (small) configuration: runs end to end on a 2-core laptop in minutes.
# Every value is spelled out; the bounds of each are in schemas/params/.
seed: 0
tools:
  per_category: 4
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
