# siMLPe (Guo et al. 2023) in its published H3.6M setting, on 3D joint positions as siMLPe reads them:
# the 22 moving joints of H3.6M-32 by FK with the global rotation and translation zeroed (66 values, mm).
# DCT over the 50 input frames, 48 blocks of temporal FC + LayerNorm + residual, no activations, the
# last observed frame added; 10 predicted frames fed back to reach 25; loss: per-joint L2 of the
# positions + of their velocities; Adam lr 3e-4, weight decay 1e-4, batch 256, 40k iterations, lr
# 1e-5 from 30k on; random time reversal. 0.14M parameters on 66 values.
# Normalisation: siMLPe feeds the positions in metres, not standardised; std_floor 1.0 (metres) gives
# every coordinate the same 1 m scale, so the network sees metres (about the training mean) and the
# loss is the per-joint distance in metres, as siMLPe's.
# Data (train S1, S6-S9; validation S11; test S5):
#   shapecast pack h36m <folder> -o data/h36m_mao_joints.h5 --split mao --representation joints
# Evaluate (MPJPE over the 32 joints, as published):
#   shapecast evaluate -c runs/h36m/simlpe_joints/last.pt --model zero_velocity --data data/h36m_mao_joints.h5 --protocol mao256 -o results/h36m_simlpe_joints
model:
  name: dct_mlp
  output_frames: 10
  num_blocks: 48
  layer_norm: true
  velocity_weight: 1.0
data:
  store: data/h36m_mao_joints.h5
  train_split: train
  val_split: val
  past_frames: 50
  future_frames: 10
  time_reversal: true
  std_floor: 1.0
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
  zero_root_orientation: true  # no root columns in joint positions: nothing to leave out
  zero_translation: true
  ignore_constant_dims: true
eval:
  every: 1000
  windows: 256
  future_frames: 25
run:
  out_dir: runs/h36m/simlpe_joints
  seed: 0
