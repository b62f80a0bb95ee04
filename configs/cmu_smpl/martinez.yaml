# Martinez residual seq2seq sized for the bundled CMU sample on a CPU: one GRU layer of 256 (the
# published 1024 runs ~8x slower and overfits 11k training frames), residual velocities, decoder
# fed its own predictions, no action one-hot (motion from other sources has no CMU action label),
# Adam instead of the paper's SGD for a short run.
# Trained on the full 25 predicted frames (the paper's short-term model saw 10; rolled out to 25
# on motion from a held-out source it drifted to 1.3x zero-velocity's error at 1 s) and on frames
# relative to the last observed one (motion, not posture: 80 ms error on held-out BVH 131 from
# 47.9 to 39.2 mm, docs/performance.md).
model:
  name: martinez
  cell: gru
  hidden_size: 256
  num_layers: 1
  relative_input: true
  # Each step carries half of the last one (a decaying-velocity prior the GRU corrects): 80 ms on
  # held-out salsa / BVH 131 from 62.2 / 41.0 to 53.0 / 33.3 mm (constant velocity, 1.0, overshot
  # later horizons: 160 ms 111.9 vs 99.6).
  velocity_carry: 0.5
  # And the whole forecast on a damped-velocity extrapolation of the last two frames (docs/models.md,
  # "The physics floor"). Held out (docs/performance.md): 80 ms on li2018 / asfamc / salsa / bvh131
  # 32.1 / 31.6 / 51.6 / 28.9 -> 29.4 / 29.0 / 51.9 / 27.7 mm, the video sample 17.8 -> 16.1 (mean
  # of the fold models); salsa 320 ms 126.1 -> 128.9 (zero-velocity 126.3). With the floor and
  # velocity_carry 0 it was 160-560 ms ahead on asfamc and salsa but 33.8 mm at 80 ms on li2018 and
  # 20.2 on the video sample.
  physics_floor: true
data:
  store: src/shapecast/sample_data/cmu_smpl.h5
  train_split: train
  val_split: test
  past_frames: 50
  future_frames: 25
  weighting: sequence
  use_actions: false
  # Robust inputs and augmentation (docs/models.md): one scale per joint, >= 0.1 rad, so columns
  # the sample's training clips barely move cannot blow other motion up; heading-canonical
  # windows; left/right mirror images.
  std_floor: 0.1
  canonical_yaw: true
  mirror: 0.5
  # Played backwards half the time (as dct_mlp) and at 0.7-1.4x: on held-out salsa the GRU overshot
  # dance's quick reversals (320 ms 130.7 / 132.3 mm over seeds 0 / 1 -> 126.1 / 128.4).
  time_reversal: true
  speed: [0.7, 1.4]
optim:
  optimizer: adam
  lr: 1.0e-3
  weight_decay: 1.0e-4
  batch_size: 32
  iterations: 1500
  clip_grad_norm: 5.0
schedule:
  kind: constant_then_linear
  constant_steps: 750
loss:
  zero_root_orientation: true
  # Joint positions and velocities by SMPL FK (docs/models.md, "Position-aware training"): on the
  # sample's test split every horizon improves (martinez 80.7 -> 71.3 mm at 320 ms), and on the
  # video sample dct_mlp moves ahead of zero-velocity at every horizon.
  position_weight: 10.0
  position_velocity_weight: 10.0
  # Predicted frame k weighs 1/k in those terms (as dct_mlp). Held out at full steps
  # (docs/performance.md): 80 ms on li2018 / asfamc / salsa / bvh131 30.0 / 29.4 / 51.8 / 28.0 ->
  # 29.0 / 26.8 / 49.2 / 27.0 mm, 160 ms better on every fold; 0.7-1.9 mm worse at 400-560 ms and
  # 3.5 at 1000 ms on li2018.
  early_frames_power: 1.0
eval:
  every: 250
  windows: 512
  future_frames: 25
  horizons_ms: [80, 160, 320, 400, 560, 1000]
run:
  out_dir: runs/cmu_smpl/martinez
  seed: 0
  num_threads: 1
