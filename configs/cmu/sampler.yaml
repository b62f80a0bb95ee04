# The sampler (docs/diverse.md) for the CMU variant of the stochastic protocol (diverse_cmu): 16
# joints relative to the root, global rotation kept, at 50 Hz; 25 observed + 100 predicted frames.
# Data: shapecast pack cmu <folder with train/ and test/> -o data/cmu_joints48_50hz.h5 --fps 50 --representation cmu_joints48
#   shapecast train -c configs/cmu/sampler.yaml        (10 CPU minutes)
#   shapecast evaluate -c runs/cmu/sampler/last.pt --model zero_velocity --data data/cmu_joints48_50hz.h5 --protocol diverse_cmu -o results/cmu_diverse
model:
  name: sampler
  objective: best_of_k
  hidden: 512
  encoder_blocks: 2
  decoder_blocks: 2
  # Dropout and the time-reversed, re-timed windows below: without them the sampler learns the
  # CMU training windows by heart within ~2000 steps (train ADE 0.13, test 0.45; docs/diverse.md).
  dropout: 0.2
  latent_dim: 32
  past_coefficients: 0
  dct_coefficients: 20
  train_samples: 10
  diversity_weight: 1.0
  diversity_scale: 0.5
  sample_weight: 0.2
data:
  store: data/cmu_joints48_50hz.h5
  train_split: train
  val_split: test
  past_frames: 25
  future_frames: 100
  # One scale for every joint, 0.5 m (no joint's std reaches it): the loss is in half-metres,
  # the protocol's unit, whatever joint it is.
  std_floor: 0.5
  mirror: 0.5
  time_reversal: true
  speed: [0.8, 1.25]
optim:
  optimizer: adamw
  lr: 1.0e-3
  weight_decay: 1.0e-4
  batch_size: 64
  iterations: 20000
  minutes: 10
schedule:
  kind: constant_then_linear
  constant_steps: 10000
loss:
  zero_root_orientation: true
eval:
  every: 1000
  windows: 256
  future_frames: 100
  horizons_ms: [80, 160, 320, 560, 1000, 2000]
run:
  out_dir: runs/cmu/sampler
  seed: 0
  num_threads: 1
