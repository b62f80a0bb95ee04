# The 15-minute CPU recipe on CMU-Mocap (Li et al. 2018): siMLPe's network (DCT over 50 frames,
# 48 blocks, 10 frames fed back) predicting exponential maps, so it drives a body, trained on the
# angle terms plus joint positions and joint velocities by forward kinematics of the skeleton
# (loss.position_*: global rotation and translation zeroed, as the MPJPE protocols score them).
# Batch 64 and lr 1e-3 buy four times the steps of batch 256 in the same minutes; the lr holds for
# the first half of the budget, then decays linearly to zero (optim.minutes lays the schedule over
# the budget, not the step count).
# Data: shapecast pack cmu <folder with train/ and test/> -o data/cmu_li2018.h5 --fps 25
#   shapecast train -c configs/cmu/best15.yaml          (15 minutes, any machine)
model:
  name: dct_mlp
  output_frames: 10
  num_blocks: 48
  layer_norm: true
  velocity_weight: 1.0
  # The forecast on a damped-velocity extrapolation of the last frames (docs/models.md). cmu256,
  # 15 minutes each, the two at once (docs/performance.md): MPJPE 80 / 160 / 320 / 1000 ms
  # 37.1 / 66.9 / 102.3 / 124.4 -> 33.0 / 59.8 / 97.5 / 122.5 mm (560 ms: 115.7 -> 120.3).
  physics_floor: true
data:
  store: data/cmu_li2018.h5
  train_split: train
  val_split: none
  past_frames: 50
  future_frames: 10
  time_reversal: true
optim:
  optimizer: adam
  lr: 1.0e-3
  weight_decay: 1.0e-4
  batch_size: 64
  iterations: 20000
  minutes: 15
schedule:
  kind: constant_then_linear
  constant_steps: 10000
loss:
  zero_root_orientation: true
  zero_translation: true
  ignore_constant_dims: true
  # 5, not 10: at 10 the position terms outweigh the angle terms and cmu256 Euler trailed siMLPe's
  # recipe by 0.01 rad at 320-400 ms; at 5 both metrics lead at every horizon (docs/performance.md).
  position_weight: 5.0
  position_velocity_weight: 5.0
eval:
  every: 1000000
  future_frames: 25
run:
  # float32, not compiled: run.precision bf16 + run.compile give 2.6x the steps in 15 minutes but a
  # worse model on CMU (cmu256 80 ms 31.2 vs 28.0 mm; docs/performance.md).
  precision: fp32
  compile: false
  out_dir: runs/cmu/best15
  seed: 0
