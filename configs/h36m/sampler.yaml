# The sampler (docs/diverse.md) for the field's stochastic protocol on Human3.6M (diverse_h36m:
# DLow, GSPS, BeLFusion, HumanMAC): 16 joints relative to the root with the global rotation kept,
# 50 Hz, 25 observed + 100 predicted frames, train S1 S5 S6 S7 S8, test S9 S11, K = 50.
# The network and objective of configs/cmu/sampler.yaml (tuned there, on the CMU variant), on
# Human3.6M's ~20x more training frames: a 30-minute CPU budget (any machine), or on a GPU
# --set run.device=cuda --set optim.minutes=null --set optim.iterations=100000 --set optim.batch_size=256.
#   shapecast pack h36m /path/to/h3.6m/dataset -o data/h36m_dlow.h5 --fps 50 --split dlow --representation h36m_joints48
#   shapecast train --config configs/h36m/sampler.yaml
#   shapecast evaluate -c runs/h36m/sampler/last.pt --model zero_velocity --data data/h36m_dlow.h5 --protocol diverse_h36m -o results/h36m_diverse
# No validation: S9 and S11 are the test subjects, they never pick a checkpoint (last.pt is scored).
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
  store: data/h36m_dlow.h5
  train_split: train
  val_split: none
  past_frames: 25
  future_frames: 100
  # One 0.5 m scale for every joint: the loss is in the protocol's unit, whatever the joint.
  std_floor: 0.5
  mirror: 0.5
  time_reversal: true
  speed: [0.8, 1.25]
optim:
  optimizer: adamw
  lr: 1.0e-3
  weight_decay: 1.0e-4
  batch_size: 64
  iterations: 100000
  minutes: 30
schedule:
  kind: constant_then_linear
  constant_steps: 50000
loss:
  zero_root_orientation: true
eval:
  every: 1000000
  future_frames: 100
  horizons_ms: [80, 160, 320, 560, 1000, 2000]
run:
  out_dir: runs/h36m/sampler
  seed: 0
