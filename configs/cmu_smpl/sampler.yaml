# The bundled sampler (src/shapecast/checkpoints/sampler_cmu_smpl.pt, docs/diverse.md): K futures of
# 2 s (50 frames) from 1 s observed (25 frames) of SMPL motion at 25 fps, trained on the bundled CMU
# sample (src/shapecast/sample_data/cmu_smpl.h5, smpl72) for a few CPU minutes. Small on purpose:
# 96 hidden units and 10 DCT coefficients each way keep the checkpoint (weights and Adam state)
# under 3 MB. The min-over-K objective with the diversity term, as configs/cmu/sampler.yaml.
#   shapecast train --config configs/cmu_smpl/sampler.yaml   (make pretrained ships its last.pt)
model:
  name: sampler
  objective: best_of_k
  hidden: 96
  encoder_blocks: 1
  decoder_blocks: 1
  latent_dim: 16
  past_coefficients: 10
  dct_coefficients: 10
  train_samples: 10
  diversity_weight: 1.0
  diversity_scale: 1.0
  sample_weight: 0.2
data:
  store: src/shapecast/sample_data/cmu_smpl.h5
  train_split: train
  val_split: test
  past_frames: 25
  future_frames: 50
  time_reversal: true
  # The bundled dct_mlp's robust inputs (configs/cmu_smpl/dct_mlp.yaml): one scale per joint
  # (>= 0.1 rad), heading-canonical windows, mirror images, playback at 0.8-1.25x.
  std_floor: 0.1
  canonical_yaw: true
  mirror: 0.5
  speed: [0.8, 1.25]
optim:
  optimizer: adamw
  lr: 1.0e-3
  weight_decay: 1.0e-4
  batch_size: 64
  iterations: 20000
  minutes: 5
schedule:
  kind: constant_then_linear
  constant_steps: 10000
loss:
  zero_root_orientation: true
eval:
  every: 1000
  windows: 512
  future_frames: 50
  horizons_ms: [80, 160, 320, 560, 1000, 2000]
run:
  out_dir: runs/cmu_smpl/sampler
  seed: 0
  num_threads: 1
