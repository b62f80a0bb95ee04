# Thesis Table 4 (section 5.1.5): Adam, lr 1e-3, L2 5e-5, 2000 epochs (100 constant + 1900 linear
# decay to 0), window-2 subsampling of the 50 Hz thesis data, 3 RNN layers of 512, windows of 99
# frames with prediction from frame 51 (50 observed + 49 predicted), Euclidean (MSE) loss with the
# root orientation zeroed (4.4.2.1), mean/std over all data (pack with --stats all).
# Epochs -> iterations: one epoch draws one window per training movement (176, thesis 4.3.1.1);
# at batch 16 that is 11 steps, so 2000 epochs = 22000 iterations, 100 epochs = 1100.
# Table 4's "window200" is Figure 16's "200 frames, window 2": the window-2 subsampling 4.3.1.2 chose.
# Data: shapecast pack thesis <thesis.h5> -o data/thesis.h5 --stats all
# Cell: the variant of the thesis's Table 8 (average over 15 actions) for this network.
model:
  name: srivastava
  cell: lstm
  hidden_size: 512
  num_layers: 3
  input_type: repeated  # thesis 4.4.1 / 5.2: the repeated last frame beat hidden frames
  loss_on_observed: true  # thesis 4.4.2.1: loss over all 99 frames
data:
  store: data/thesis.h5
  train_split: train
  val_split: test
  past_frames: 50
  future_frames: 49
  subsample: window-2
  weighting: sequence
optim:
  optimizer: adam
  lr: 1.0e-3
  weight_decay: 5.0e-5
  batch_size: 16
  iterations: 22000
schedule:
  kind: constant_then_linear
  constant_steps: 1100
loss:
  zero_root_orientation: true
eval:
  every: 1100
  windows: 1000
  future_frames: 49
run:
  out_dir: runs/thesis/srivastava
  seed: 0
