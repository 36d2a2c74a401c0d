# Generated from pipeline/registry.py by `scf dvc sync`; do not edit by hand.
stages:
  tools:
    cmd: scf run stage tools
    deps:
      - physics/__init__.py
      - physics/tools.py
      - pipeline/__init__.py
      - pipeline/context.py
      - pipeline/errors.py
      - pipeline/memory.py
      - pipeline/params.py
      - pipeline/runtime.py
      - pipeline/store/__init__.py
      - pipeline/store/hashing.py
      - pipeline/store/layout.py
      - pipeline/store/locks.py
      - pipeline/store/reading.py
      - pipeline/store/staging.py
      - pipeline/store/validation.py
      - pipeline/store/writing.py
      - schemas/__init__.py
      - schemas/artifacts.py
      - schemas/base.py
      - schemas/params/tools.py
      - schemas/tools.py
      - stages/__init__.py
      - stages/tools.py
      - stages/tools_codec.py
    params:
      - seed
      - tools
    outs:
      - artifacts/tools.zarr
  simulate:
    cmd: scf run stage simulate
    deps:
      - physics/__init__.py
      - physics/coupling.py
      - physics/environment.py
      - physics/pads.py
      - physics/quiet.py
      - physics/rotations.py
      - physics/scene.py
      - physics/session.py
      - physics/simulation.py
      - physics/tasks.py
      - physics/tools.py
      - pipeline/__init__.py
      - pipeline/context.py
      - pipeline/errors.py
      - pipeline/memory.py
      - pipeline/params.py
      - pipeline/runtime.py
      - pipeline/store/__init__.py
      - pipeline/store/hashing.py
      - pipeline/store/layout.py
      - pipeline/store/locks.py
      - pipeline/store/reading.py
      - pipeline/store/staging.py
      - pipeline/store/validation.py
      - pipeline/store/writing.py
      - schemas/__init__.py
      - schemas/artifacts.py
      - schemas/base.py
      - schemas/dynamics.py
      - schemas/params/scene.py
      - schemas/tools.py
      - stages/__init__.py
      - stages/common.py
      - stages/simulate.py
      - stages/tools_codec.py
      - artifacts/tools.zarr
    params:
      - seed
      - scene
      - episodes
    outs:
      - artifacts/sim/dynamics.zarr
  tactile:
    cmd: scf run stage tactile
    deps:
      - physics/__init__.py
      - physics/coupling.py
      - physics/effects/__init__.py
      - physics/effects/base.py
      - physics/effects/camera.py
      - physics/effects/material.py
      - physics/effects/spatial.py
      - physics/environment.py
      - physics/pads.py
      - physics/quiet.py
      - physics/rotations.py
      - physics/scene.py
      - physics/sensor.py
      - physics/simulation.py
      - physics/tasks.py
      - physics/tools.py
      - pipeline/__init__.py
      - pipeline/context.py
      - pipeline/errors.py
      - pipeline/memory.py
      - pipeline/params.py
      - pipeline/runtime.py
      - pipeline/store/__init__.py
      - pipeline/store/hashing.py
      - pipeline/store/layout.py
      - pipeline/store/locks.py
      - pipeline/store/reading.py
      - pipeline/store/staging.py
      - pipeline/store/validation.py
      - pipeline/store/writing.py
      - schemas/__init__.py
      - schemas/artifacts.py
      - schemas/base.py
      - schemas/dynamics.py
      - schemas/params/scene.py
      - schemas/params/sensor.py
      - schemas/tactile.py
      - stages/__init__.py
      - stages/common.py
      - stages/sensor_setup.py
      - stages/tactile.py
      - artifacts/sim/dynamics.zarr
    params:
      - seed
      - sensor
    outs:
      - artifacts/sim/tactile.zarr
  label-prob:
    cmd: scf run stage label-prob
    deps:
      - physics/__init__.py
      - physics/coupling.py
      - physics/environment.py
      - physics/labels.py
      - physics/pads.py
      - physics/quiet.py
      - physics/rotations.py
      - physics/scene.py
      - physics/simulation.py
      - physics/tasks.py
      - physics/tools.py
      - pipeline/__init__.py
      - pipeline/context.py
      - pipeline/errors.py
      - pipeline/memory.py
      - pipeline/params.py
      - pipeline/runtime.py
      - pipeline/store/__init__.py
      - pipeline/store/hashing.py
      - pipeline/store/layout.py
      - pipeline/store/locks.py
      - pipeline/store/reading.py
      - pipeline/store/staging.py
      - pipeline/store/validation.py
      - pipeline/store/writing.py
      - schemas/__init__.py
      - schemas/artifacts.py
      - schemas/base.py
      - schemas/dynamics.py
      - schemas/labels.py
      - schemas/params/labels.py
      - schemas/params/scene.py
      - schemas/tools.py
      - stages/__init__.py
      - stages/common.py
      - stages/label_prob.py
      - artifacts/tools.zarr
      - artifacts/sim/dynamics.zarr
    params:
      - seed
      - label_prob
    outs:
      - artifacts/sim/label_prob.zarr
  label-force:
    cmd: scf run stage label-force
    deps:
      - physics/__init__.py
      - physics/coupling.py
      - physics/environment.py
      - physics/force_labels.py
      - physics/labels.py
      - physics/pads.py
      - physics/quiet.py
      - physics/rotations.py
      - physics/scene.py
      - physics/simulation.py
      - physics/tasks.py
      - physics/tools.py
      - pipeline/__init__.py
      - pipeline/context.py
      - pipeline/errors.py
      - pipeline/memory.py
      - pipeline/params.py
      - pipeline/runtime.py
      - pipeline/store/__init__.py
      - pipeline/store/hashing.py
      - pipeline/store/layout.py
      - pipeline/store/locks.py
      - pipeline/store/reading.py
      - pipeline/store/staging.py
      - pipeline/store/validation.py
      - pipeline/store/writing.py
      - schemas/__init__.py
      - schemas/artifacts.py
      - schemas/base.py
      - schemas/dynamics.py
      - schemas/labels.py
      - schemas/params/labels.py
      - schemas/params/scene.py
      - schemas/tools.py
      - stages/__init__.py
      - stages/common.py
      - stages/label_force.py
      - artifacts/tools.zarr
      - artifacts/sim/dynamics.zarr
      - artifacts/sim/label_prob.zarr
    params:
      - seed
      - label_force
    outs:
      - artifacts/sim/label_force.zarr
  measure:
    cmd: scf run stage measure
    deps:
      - physics/__init__.py
      - physics/calibration.py
      - physics/coupling.py
      - physics/effects/__init__.py
      - physics/effects/base.py
      - physics/effects/camera.py
      - physics/effects/material.py
      - physics/effects/spatial.py
      - physics/environment.py
      - physics/force_labels.py
      - physics/labels.py
      - physics/pads.py
      - physics/quiet.py
      - physics/rig.py
      - physics/rotations.py
      - physics/scene.py
      - physics/sensor.py
      - physics/session.py
      - physics/simulation.py
      - physics/tasks.py
      - physics/tools.py
      - physics/world.py
      - pipeline/__init__.py
      - pipeline/context.py
      - pipeline/errors.py
      - pipeline/memory.py
      - pipeline/params.py
      - pipeline/runtime.py
      - pipeline/store/__init__.py
      - pipeline/store/hashing.py
      - pipeline/store/layout.py
      - pipeline/store/locks.py
      - pipeline/store/reading.py
      - pipeline/store/staging.py
      - pipeline/store/validation.py
      - pipeline/store/writing.py
      - schemas/__init__.py
      - schemas/artifacts.py
      - schemas/base.py
      - schemas/measurement.py
      - schemas/oracle.py
      - schemas/params/labels.py
      - schemas/params/measure.py
      - schemas/params/scene.py
      - schemas/params/sensor.py
      - schemas/params/tools.py
      - schemas/world.py
      - stages/__init__.py
      - stages/common.py
      - stages/measure.py
      - stages/recording.py
      - worlds
    params:
      - seed
      - measure
      - label_prob
      - label_force
    outs:
      - artifacts/real/measured.zarr
      - artifacts/real/calibration.zarr
      - artifacts/real/oracle.zarr
  calibrate:
    cmd: scf run stage calibrate
    deps:
      - physics/__init__.py
      - physics/calibration.py
      - physics/effects/__init__.py
      - physics/effects/base.py
      - physics/effects/camera.py
      - physics/effects/material.py
      - physics/effects/spatial.py
      - physics/pads.py
      - physics/rotations.py
      - physics/sensor.py
      - pipeline/__init__.py
      - pipeline/context.py
      - pipeline/errors.py
      - pipeline/memory.py
      - pipeline/params.py
      - pipeline/runtime.py
      - pipeline/store/__init__.py
      - pipeline/store/hashing.py
      - pipeline/store/layout.py
      - pipeline/store/locks.py
      - pipeline/store/reading.py
      - pipeline/store/staging.py
      - pipeline/store/validation.py
      - pipeline/store/writing.py
      - schemas/__init__.py
      - schemas/artifacts.py
      - schemas/base.py
      - schemas/measurement.py
      - schemas/params/real.py
      - schemas/params/sensor.py
      - stages/__init__.py
      - stages/calibrate.py
      - artifacts/real/calibration.zarr
    params:
      - seed
      - calibrate
    outs:
      - artifacts/real/calibration.json
  label-real:
    cmd: scf run stage label-real
    deps:
      - physics/__init__.py
      - physics/effects/__init__.py
      - physics/effects/base.py
      - physics/effects/camera.py
      - physics/effects/material.py
      - physics/effects/spatial.py
      - physics/environment.py
      - physics/labels.py
      - physics/pads.py
      - physics/pseudo_labels.py
      - physics/rotations.py
      - physics/sensor.py
      - physics/socp.py
      - physics/socp_frame.py
      - physics/socp_problem.py
      - pipeline/__init__.py
      - pipeline/context.py
      - pipeline/errors.py
      - pipeline/memory.py
      - pipeline/params.py
      - pipeline/runtime.py
      - pipeline/store/__init__.py
      - pipeline/store/hashing.py
      - pipeline/store/layout.py
      - pipeline/store/locks.py
      - pipeline/store/reading.py
      - pipeline/store/staging.py
      - pipeline/store/validation.py
      - pipeline/store/writing.py
      - schemas/__init__.py
      - schemas/artifacts.py
      - schemas/base.py
      - schemas/measurement.py
      - schemas/params/labels.py
      - schemas/params/real.py
      - schemas/params/sensor.py
      - schemas/real.py
      - stages/__init__.py
      - stages/label_real.py
      - artifacts/real/measured.zarr
      - artifacts/real/calibration.json
    params:
      - seed
      - label_real
      - label_prob
    outs:
      - artifacts/real/labels.zarr
  replay:
    cmd: scf run stage replay
    deps:
      - physics/__init__.py
      - physics/coupling.py
      - physics/effects/__init__.py
      - physics/effects/base.py
      - physics/effects/camera.py
      - physics/effects/material.py
      - physics/effects/spatial.py
      - physics/environment.py
      - physics/labels.py
      - physics/pads.py
      - physics/pseudo_labels.py
      - physics/quiet.py
      - physics/replay.py
      - physics/rotations.py
      - physics/scene.py
      - physics/sensor.py
      - physics/simulation.py
      - physics/socp.py
      - physics/socp_frame.py
      - physics/socp_problem.py
      - physics/tasks.py
      - physics/tools.py
      - pipeline/__init__.py
      - pipeline/context.py
      - pipeline/errors.py
      - pipeline/memory.py
      - pipeline/params.py
      - pipeline/runtime.py
      - pipeline/store/__init__.py
      - pipeline/store/hashing.py
      - pipeline/store/layout.py
      - pipeline/store/locks.py
      - pipeline/store/reading.py
      - pipeline/store/staging.py
      - pipeline/store/validation.py
      - pipeline/store/writing.py
      - schemas/__init__.py
      - schemas/artifacts.py
      - schemas/base.py
      - schemas/dynamics.py
      - schemas/measurement.py
      - schemas/params/labels.py
      - schemas/params/real.py
      - schemas/params/replay.py
      - schemas/params/scene.py
      - schemas/params/sensor.py
      - schemas/real.py
      - schemas/replay.py
      - stages/__init__.py
      - stages/common.py
      - stages/replay.py
      - stages/sensor_setup.py
      - artifacts/real/measured.zarr
    params:
      - seed
      - replay
      - scene
      - sensor
    outs:
      - artifacts/real/replay.zarr
  diagnose:
    cmd: scf run stage diagnose
    deps:
      - physics/__init__.py
      - physics/diagnose/__init__.py
      - physics/diagnose/episodes.py
      - physics/diagnose/evidence.py
      - physics/diagnose/fit.py
      - physics/diagnose/geometry.py
      - physics/diagnose/lookalikes.py
      - physics/diagnose/rest.py
      - physics/diagnose/space.py
      - physics/diagnose/structure.py
      - physics/effects/__init__.py
      - physics/effects/base.py
      - physics/effects/camera.py
      - physics/effects/material.py
      - physics/effects/spatial.py
      - physics/pads.py
      - physics/rotations.py
      - physics/sensor.py
      - pipeline/__init__.py
      - pipeline/context.py
      - pipeline/errors.py
      - pipeline/memory.py
      - pipeline/params.py
      - pipeline/runtime.py
      - pipeline/store/__init__.py
      - pipeline/store/hashing.py
      - pipeline/store/layout.py
      - pipeline/store/locks.py
      - pipeline/store/reading.py
      - pipeline/store/staging.py
      - pipeline/store/validation.py
      - pipeline/store/writing.py
      - report/__init__.py
      - report/diagnose_figures.py
      - report/html.py
      - schemas/__init__.py
      - schemas/artifacts.py
      - schemas/base.py
      - schemas/dynamics.py
      - schemas/measurement.py
      - schemas/params/diagnose.py
      - schemas/params/replay.py
      - schemas/params/sensor.py
      - schemas/params/train.py
      - schemas/replay.py
      - schemas/tactile.py
      - schemas/tools.py
      - stages/__init__.py
      - stages/diagnose.py
      - stages/sensor_setup.py
      - artifacts/real/measured.zarr
      - artifacts/real/replay.zarr
      - artifacts/sim/tactile.zarr
      - artifacts/sim/dynamics.zarr
      - artifacts/real/calibration.json
      - artifacts/tools.zarr
    params:
      - seed
      - diagnose
      - sensor
      - replay
      - train
    outs:
      - artifacts/diagnose/diagnose.json
      - artifacts/diagnose/plots
    metrics:
      - artifacts/diagnose/metrics.json:
          cache: false
    plots:
      - artifacts/diagnose/steps.json:
          cache: false
          x: step
          y: heldout_rmse
  train:
    foreach:
      aligned:
        reads: artifacts/models/sim-only
      sim-only:
        reads: artifacts/real/labels.zarr
      real-only:
        reads: artifacts/real/labels.zarr
      no-tactile:
        reads: artifacts/real/labels.zarr
      no-prob:
        reads: artifacts/real/labels.zarr
      bce:
        reads: artifacts/real/labels.zarr
      tactile-2d:
        reads: artifacts/real/labels.zarr
      ncf:
        reads: artifacts/real/labels.zarr
    do:
      cmd: scf run stage train@${key}
      deps:
        - learning/__init__.py
        - learning/data.py
        - learning/force_gain.py
        - learning/kernels.py
        - learning/losses.py
        - learning/metrics.py
        - learning/ops.py
        - learning/pointnet2.py
        - learning/samples.py
        - learning/splits.py
        - learning/threshold.py
        - learning/train.py
        - learning/variants.py
        - physics/__init__.py
        - physics/environment.py
        - physics/labels.py
        - physics/pads.py
        - physics/rotations.py
        - pipeline/__init__.py
        - pipeline/context.py
        - pipeline/errors.py
        - pipeline/memory.py
        - pipeline/params.py
        - pipeline/runtime.py
        - pipeline/store/__init__.py
        - pipeline/store/hashing.py
        - pipeline/store/layout.py
        - pipeline/store/locks.py
        - pipeline/store/reading.py
        - pipeline/store/staging.py
        - pipeline/store/validation.py
        - pipeline/store/writing.py
        - schemas/__init__.py
        - schemas/artifacts.py
        - schemas/base.py
        - schemas/dynamics.py
        - schemas/labels.py
        - schemas/measurement.py
        - schemas/params/labels.py
        - schemas/params/scene.py
        - schemas/params/train.py
        - schemas/real.py
        - schemas/tactile.py
        - schemas/tools.py
        - schemas/variants.py
        - stages/__init__.py
        - stages/datasets.py
        - stages/train.py
        - artifacts/tools.zarr
        - artifacts/sim/dynamics.zarr
        - artifacts/sim/tactile.zarr
        - artifacts/sim/label_prob.zarr
        - artifacts/sim/label_force.zarr
        - artifacts/real/measured.zarr
        - artifacts/real/calibration.json
        - artifacts/real/labels.zarr
        - ${item.reads}
      params:
        - seed
        - train
        - episodes
      outs:
        - artifacts/models/${key}
      plots:
        - artifacts/plots/train-${key}.json:
            cache: false
            x: epoch
            y: train_loss
  evaluate:
    cmd: scf run stage evaluate
    deps:
      - learning/__init__.py
      - learning/data.py
      - learning/evaluation.py
      - learning/kernels.py
      - learning/losses.py
      - learning/metrics.py
      - learning/ops.py
      - learning/orderings.py
      - learning/pointnet2.py
      - learning/samples.py
      - learning/splits.py
      - learning/train.py
      - learning/variants.py
      - physics/__init__.py
      - physics/environment.py
      - physics/labels.py
      - physics/pads.py
      - physics/rotations.py
      - pipeline/__init__.py
      - pipeline/context.py
      - pipeline/errors.py
      - pipeline/memory.py
      - pipeline/params.py
      - pipeline/runtime.py
      - pipeline/store/__init__.py
      - pipeline/store/hashing.py
      - pipeline/store/layout.py
      - pipeline/store/locks.py
      - pipeline/store/reading.py
      - pipeline/store/staging.py
      - pipeline/store/validation.py
      - pipeline/store/writing.py
      - report/__init__.py
      - report/figures.py
      - report/html.py
      - report/tables.py
      - schemas/__init__.py
      - schemas/artifacts.py
      - schemas/base.py
      - schemas/dynamics.py
      - schemas/evaluation.py
      - schemas/labels.py
      - schemas/measurement.py
      - schemas/oracle.py
      - schemas/params/evaluate.py
      - schemas/params/labels.py
      - schemas/params/scene.py
      - schemas/params/train.py
      - schemas/real.py
      - schemas/tactile.py
      - schemas/tools.py
      - schemas/variants.py
      - stages/__init__.py
      - stages/datasets.py
      - stages/evaluate.py
      - artifacts/tools.zarr
      - artifacts/sim/dynamics.zarr
      - artifacts/sim/tactile.zarr
      - artifacts/sim/label_prob.zarr
      - artifacts/sim/label_force.zarr
      - artifacts/real/measured.zarr
      - artifacts/real/calibration.json
      - artifacts/real/labels.zarr
      - artifacts/real/oracle.zarr
      - artifacts/models/aligned
      - artifacts/models/sim-only
      - artifacts/models/real-only
      - artifacts/models/no-tactile
      - artifacts/models/no-prob
      - artifacts/models/bce
      - artifacts/models/tactile-2d
      - artifacts/models/ncf
    params:
      - seed
      - evaluate
      - train
      - episodes
    outs:
      - artifacts/eval/tables.md
      - artifacts/eval/frames.zarr
      - artifacts/eval/views
    metrics:
      - artifacts/eval/metrics.json:
          cache: false
  semantic:
    cmd: scf run stage semantic
    deps:
      - learning/__init__.py
      - learning/data.py
      - learning/kernels.py
      - learning/losses.py
      - learning/ops.py
      - learning/pointnet2.py
      - learning/semantic.py
      - learning/semantic_data.py
      - learning/splits.py
      - learning/train.py
      - physics/__init__.py
      - physics/rotations.py
      - pipeline/__init__.py
      - pipeline/context.py
      - pipeline/errors.py
      - pipeline/memory.py
      - pipeline/params.py
      - pipeline/runtime.py
      - pipeline/store/__init__.py
      - pipeline/store/hashing.py
      - pipeline/store/layout.py
      - pipeline/store/locks.py
      - pipeline/store/reading.py
      - pipeline/store/staging.py
      - pipeline/store/validation.py
      - pipeline/store/writing.py
      - schemas/__init__.py
      - schemas/artifacts.py
      - schemas/base.py
      - schemas/measurement.py
      - schemas/oracle.py
      - schemas/params/semantic.py
      - schemas/semantic.py
      - schemas/tools.py
      - stages/__init__.py
      - stages/semantic.py
      - artifacts/tools.zarr
      - artifacts/real/measured.zarr
      - artifacts/real/oracle.zarr
    params:
      - seed
      - semantic
    outs:
      - artifacts/semantic/parts.zarr
      - artifacts/semantic/model.pt
    metrics:
      - artifacts/semantic/metrics.json:
          cache: false
  crayon-side:
    cmd: scf run stage crayon-side
    deps:
      - learning/__init__.py
      - learning/crayon_side.py
      - learning/data.py
      - learning/kernels.py
      - learning/losses.py
      - learning/ops.py
      - learning/pointnet2.py
      - learning/semantic.py
      - learning/semantic_data.py
      - learning/train.py
      - physics/__init__.py
      - physics/rotations.py
      - physics/tools.py
      - pipeline/__init__.py
      - pipeline/context.py
      - pipeline/errors.py
      - pipeline/memory.py
      - pipeline/params.py
      - pipeline/runtime.py
      - pipeline/store/__init__.py
      - pipeline/store/hashing.py
      - pipeline/store/layout.py
      - pipeline/store/locks.py
      - pipeline/store/reading.py
      - pipeline/store/staging.py
      - pipeline/store/validation.py
      - pipeline/store/writing.py
      - schemas/__init__.py
      - schemas/artifacts.py
      - schemas/base.py
      - schemas/params/crayon_side.py
      - schemas/params/semantic.py
      - schemas/params/tools.py
      - schemas/semantic.py
      - stages/__init__.py
      - stages/crayon_side.py
      - artifacts/semantic/model.pt
      - artifacts/semantic/parts.zarr
    params:
      - seed
      - crayon_side
      - tools
    outs:
      - artifacts/crayon_side/trials.json
    metrics:
      - artifacts/crayon_side/metrics.json:
          cache: false
  fields:
    cmd: scf run stage fields
    deps:
      - learning/__init__.py
      - learning/data.py
      - learning/evaluation.py
      - learning/fields.py
      - learning/kernels.py
      - learning/losses.py
      - learning/metrics.py
      - learning/ops.py
      - learning/pointnet2.py
      - learning/predict.py
      - learning/samples.py
      - learning/splits.py
      - learning/train.py
      - learning/variants.py
      - physics/__init__.py
      - physics/environment.py
      - physics/labels.py
      - physics/pads.py
      - physics/rotations.py
      - pipeline/__init__.py
      - pipeline/context.py
      - pipeline/errors.py
      - pipeline/memory.py
      - pipeline/params.py
      - pipeline/runtime.py
      - pipeline/store/__init__.py
      - pipeline/store/hashing.py
      - pipeline/store/layout.py
      - pipeline/store/locks.py
      - pipeline/store/reading.py
      - pipeline/store/staging.py
      - pipeline/store/validation.py
      - pipeline/store/writing.py
      - schemas/__init__.py
      - schemas/artifacts.py
      - schemas/base.py
      - schemas/dynamics.py
      - schemas/fields.py
      - schemas/labels.py
      - schemas/measurement.py
      - schemas/params/fields.py
      - schemas/params/labels.py
      - schemas/params/scene.py
      - schemas/params/train.py
      - schemas/semantic.py
      - schemas/tactile.py
      - schemas/tools.py
      - schemas/variants.py
      - stages/__init__.py
      - stages/datasets.py
      - stages/fields.py
      - artifacts/tools.zarr
      - artifacts/sim/dynamics.zarr
      - artifacts/sim/tactile.zarr
      - artifacts/sim/label_prob.zarr
      - artifacts/sim/label_force.zarr
      - artifacts/real/measured.zarr
      - artifacts/real/calibration.json
      - artifacts/semantic/parts.zarr
      - artifacts/models/aligned
      - artifacts/models/sim-only
      - artifacts/models/real-only
      - artifacts/models/no-tactile
      - artifacts/models/no-prob
      - artifacts/models/bce
      - artifacts/models/tactile-2d
      - artifacts/models/ncf
    params:
      - seed
      - fields
      - train
      - episodes
    outs:
      - artifacts/fields/sim.zarr
      - artifacts/fields/measured.zarr
  report:
    cmd: scf run stage report
    deps:
      - learning/__init__.py
      - learning/loop.py
      - learning/metrics.py
      - physics/__init__.py
      - physics/rotations.py
      - pipeline/__init__.py
      - pipeline/context.py
      - pipeline/errors.py
      - pipeline/memory.py
      - pipeline/params.py
      - pipeline/runtime.py
      - pipeline/store/__init__.py
      - pipeline/store/hashing.py
      - pipeline/store/layout.py
      - pipeline/store/locks.py
      - pipeline/store/reading.py
      - pipeline/store/staging.py
      - pipeline/store/validation.py
      - pipeline/store/writing.py
      - report/__init__.py
      - report/fields_view.py
      - report/figures.py
      - report/html.py
      - report/loop.py
      - report/tables.py
      - schemas/__init__.py
      - schemas/artifacts.py
      - schemas/base.py
      - schemas/fields.py
      - stages/__init__.py
      - stages/report.py
      - loop.json
      - artifacts/eval/metrics.json
      - artifacts/eval/tables.md
      - artifacts/eval/views
      - artifacts/real/calibration.json
      - artifacts/diagnose/diagnose.json
      - artifacts/diagnose/plots
      - artifacts/fields/measured.zarr
      - artifacts/semantic/metrics.json
      - artifacts/crayon_side/metrics.json
      - artifacts/plots/train-aligned.json
      - artifacts/plots/train-sim-only.json
      - artifacts/plots/train-real-only.json
      - artifacts/plots/train-no-tactile.json
      - artifacts/plots/train-no-prob.json
      - artifacts/plots/train-bce.json
      - artifacts/plots/train-tactile-2d.json
      - artifacts/plots/train-ncf.json
    params:
      - seed
    outs:
      - artifacts/report/index.html
