model:
  name: sampler
  input_dim: 72
  past_frames: 25
  num_actions: 0
  relative_input: false
  physics_floor: false
  floor_frames: 25
  representation: ''
  future_frames: 50
  objective: best_of_k
  latent_dim: 16
  hidden: 96
  encoder_blocks: 1
  decoder_blocks: 1
  dropout: 0.0
  past_coefficients: 10
  dct_coefficients: 10
  train_samples: 10
  diversity_weight: 1.0
  diversity_scale: 1.0
  sample_weight: 0.2
  kl_weight: 0.1
  mean_weight: 1.0
data:
  store: src/shapecast/sample_data/cmu_smpl.h5
  train_split: train
  val_split: test
  past_frames: 25
  future_frames: 50
  subsample: none
  weighting: windows
  time_reversal: true
  use_actions: false
  std_floor: 0.1
  canonical_yaw: true
  mirror: 0.5
  speed:
  - 0.8
  - 1.25
  betas_spread: 0.0
  rates: null
  observed_noise_deg: 0.0
optim:
  optimizer: adamw
  lr: 0.001
  weight_decay: 0.0001
  betas:
  - 0.9
  - 0.999
  momentum: 0.0
  clip_grad_norm: null
  batch_size: 64
  iterations: 20000
  minutes: 5
schedule:
  kind: constant_then_linear
  constant_steps: 10000
  step_every: 10000
  gamma: 0.95
  milestones: []
  factors: []
loss:
  zero_root_orientation: true
  zero_translation: false
  ignore_constant_dims: true
  position_weight: 0.0
  position_velocity_weight: 0.0
  early_frames_power: 0.0
eval:
  every: 1000
  windows: 512
  future_frames: 50
  seed: 1234567890
  batch_size: 256
  horizons_ms:
  - 80
  - 160
  - 320
  - 560
  - 1000
  - 2000
run:
  out_dir: runs/cmu_smpl/sampler
  seed: 0
  device: auto
  num_threads: 1
  log_every: 10
  progress: true
  precision: fp32
  compile: false
