# Martinez et al. 2017, residual supervised multi-action (MA) model, published settings
# (../shared/docs/benchmarks.md section 1): one GRU layer of 1024, residual velocities, action
# one-hot, decoder fed its own predictions, SGD lr 0.005 x0.95 every 10k steps, gradient clipping
# at 5, batch 16, 100k iterations; 50 observed frames, 10 supervised (the short-term model),
# validation rolled out to 25 frames (1 s). A random sequence then a random window (weighting:
# sequence), as the paper's batch sampling. Columns constant over the training set are ignored.
# Data: shapecast pack h36m <folder of S*/action_subact.txt> -o data/h36m.h5   (25 fps, train S1,S6-S9,S11, test S5)
model:
  name: martinez
  cell: gru
  hidden_size: 1024
  num_layers: 1
  residual: true
  tied: true
data:
  store: data/h36m.h5
  train_split: train
  val_split: test
  past_frames: 50
  future_frames: 10
  weighting: sequence
  use_actions: true
optim:
  optimizer: sgd
  lr: 0.005
  batch_size: 16
  iterations: 100000
  clip_grad_norm: 5.0
schedule:
  kind: step
  step_every: 10000
  gamma: 0.95
loss:
  zero_root_orientation: false
  zero_translation: false
  ignore_constant_dims: true
eval:
  every: 1000
  windows: 256
  future_frames: 25
run:
  out_dir: runs/h36m/martinez_ma
  seed: 0
