# siMLPe (Guo et al. 2023) published H3.6M settings (../shared/docs/benchmarks.md section 2):
# DCT over 50 input frames, 48 blocks of temporal FC + LayerNorm + residual, 10 predicted frames fed
# back to reach 25, loss on values + velocities, Adam with weight decay 1e-4, batch 256, 40k
# iterations, lr 3e-4 then 1e-5 after 30k, random time reversal; global rotation and translation
# out of the loss (the Mao protocol zeroes them). siMLPe reads 3D joint positions; here it reads the
# store's exponential maps (h36m99), the same network on another representation.
# Data: shapecast pack h36m <folder> -o data/h36m_mao.h5 --split mao   (train S1,S6-S9, val S11, test S5)
model:
  name: dct_mlp
  output_frames: 10
  num_blocks: 48
  layer_norm: true
  velocity_weight: 1.0
data:
  store: data/h36m_mao.h5
  train_split: train
  val_split: val
  past_frames: 50
  future_frames: 10
  time_reversal: true
optim:
  optimizer: adam
  lr: 3.0e-4
  weight_decay: 1.0e-4
  batch_size: 256
  iterations: 40000
schedule:
  kind: piecewise
  milestones: [30000]
  factors: [0.0333333333]  # 3e-4 -> 1e-5
loss:
  zero_root_orientation: true
  zero_translation: true
  ignore_constant_dims: true
eval:
  every: 1000
  windows: 256
  future_frames: 25
run:
  out_dir: runs/h36m/dct_mlp
  seed: 0
