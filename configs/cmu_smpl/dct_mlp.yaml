# dct_mlp (siMLPe) sized for the bundled CMU sample (src/shapecast/sample_data/cmu_smpl.h5:
# smpl72 at 25 fps, 72 train / 24 test sequences) and a few minutes of CPU training. The network is
# siMLPe's (48 blocks over 50 frames); it predicts all 25 frames (1 s) in one pass instead of
# siMLPe's 10-then-feed-back, which keeps one 1-s forecast under 2 ms on a laptop CPU.
# 1200 iterations: on 11k training frames longer runs overfit (3000 iterations: best at 1000).
model:
  name: dct_mlp
  output_frames: 25
  num_blocks: 48
  # Frames relative to the last observed one: motion, not posture (the cross-source benchmark,
  # docs/performance.md: on held-out salsa it turns a loss to zero-velocity at 400-1000 ms into a win).
  relative_input: true
  # The forecast on a damped-velocity extrapolation of the last two frames (docs/models.md, "The
  # physics floor"; step factors fitted to the training split, then learned). Held out
  # (docs/performance.md, "Generalization across sources"): 80 ms on li2018 / asfamc / salsa /
  # bvh131 29.0 / 30.0 / 47.0 / 29.5 -> 27.5 / 29.6 / 47.1 / 27.4 mm, on the video sample 15.6 ->
  # 12.4 mm (mean of the four fold models); salsa 160-400 ms 2.4-4.0 mm behind.
  physics_floor: true
data:
  store: src/shapecast/sample_data/cmu_smpl.h5
  train_split: train
  val_split: test
  past_frames: 50
  future_frames: 25
  # A clip uniformly, then a window in it (as martinez): the few long clips of one source do not
  # outvote the rest. Held out li2018 (18 training clips, 14 of them salsa): 1000 ms 111.7 -> 109.2 mm,
  # every horizon better (docs/performance.md, "Generalization across sources").
  weighting: sequence
  time_reversal: true
  # Robust inputs and augmentation (docs/models.md): one scale per joint, >= 0.1 rad, so columns
  # the sample's training clips barely move cannot blow other motion up; heading-canonical
  # windows; left/right mirror images; playback at 0.8-1.25x.
  std_floor: 0.1
  canonical_yaw: true
  mirror: 0.5
  speed: [0.8, 1.25]
optim:
  optimizer: adamw
  lr: 1.0e-3
  weight_decay: 1.0e-4
  batch_size: 64
  iterations: 1200
schedule:
  kind: constant_then_linear
  constant_steps: 600
loss:
  zero_root_orientation: true
  # Joint positions and velocities by SMPL FK (docs/models.md, "Position-aware training"): on the
  # sample's test split every horizon improves (martinez 80.7 -> 71.3 mm at 320 ms), and on the
  # video sample dct_mlp moves ahead of zero-velocity at every horizon.
  position_weight: 10.0
  position_velocity_weight: 10.0
  # Predicted frame k weighs 1/k in those terms: the first frames, nearly physics, matched tightly.
  # Held out at a quarter of the steps (docs/performance.md): 80 ms better on every fold (li2018
  # 31.6 -> 27.9 mm) and on the video sample (mean of the fold models 14.4 -> 13.8), bvh131 better
  # at every horizon; asfamc 8 mm worse at 1000 ms.
  early_frames_power: 1.0
eval:
  every: 200
  windows: 512
  future_frames: 25
run:
  out_dir: runs/cmu_smpl/dct_mlp
  seed: 0
  num_threads: 1
