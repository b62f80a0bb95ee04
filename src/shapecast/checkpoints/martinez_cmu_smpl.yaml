model:
  name: martinez
  input_dim: 72
  past_frames: 50
  num_actions: 0
  relative_input: true
  physics_floor: true
  floor_frames: 25
  representation: smpl72
  cell: gru
  hidden_size: 256
  num_layers: 1
  residual: true
  velocity_carry: 0.5
  tied: true
  dropout: 0.0
  init_scale: 0.04
data:
  store: src/shapecast/sample_data/cmu_smpl.h5
  train_split: train
  val_split: test
  past_frames: 50
  future_frames: 25
  subsample: none
  weighting: sequence
  time_reversal: true
  use_actions: false
  std_floor: 0.1
  canonical_yaw: true
  mirror: 0.5
  speed:
  - 0.7
  - 1.4
  betas_spread: 0.0
  rates: null
  observed_noise_deg: 0.0
optim:
  optimizer: adam
  lr: 0.001
  weight_decay: 0.0001
  betas:
  - 0.9
  - 0.999
  momentum: 0.0
  clip_grad_norm: 5.0
  batch_size: 32
  iterations: 1500
  minutes: null
schedule:
  kind: constant_then_linear
  constant_steps: 750
  step_every: 10000
  gamma: 0.95
  milestones: []
  factors: []
loss:
  zero_root_orientation: true
  zero_translation: false
  ignore_constant_dims: true
  position_weight: 10.0
  position_velocity_weight: 10.0
  early_frames_power: 1.0
eval:
  every: 250
  windows: 512
  future_frames: 25
  seed: 1234567890
  batch_size: 256
  horizons_ms:
  - 80
  - 160
  - 320
  - 400
  - 560
  - 1000
run:
  out_dir: runs/cmu_smpl/martinez
  seed: 0
  device: auto
  num_threads: 1
  log_every: 10
  progress: true
  precision: fp32
  compile: false
