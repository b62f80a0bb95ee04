# The thesis's erd_residual network (configs/thesis/erd_residual.yaml has its Table 4 settings) sized for the
# bundled CMU sample on a CPU: 1 gru layer(s) of 256 instead of 3 of 512, a short run.
# Input type and loss as the thesis: repeated last frame, MSE over the whole window, root
# orientation out of the loss; lr schedule constant then linear decay to 0.
model:
  name: erd_residual
  cell: gru
  hidden_size: 256
  num_layers: 1
  input_type: repeated
  loss_on_observed: true
data:
  store: src/shapecast/sample_data/cmu_smpl.h5
  train_split: train
  val_split: test
  past_frames: 50
  future_frames: 25
  weighting: sequence
optim:
  optimizer: adam
  lr: 1.0e-3
  weight_decay: 5.0e-5
  batch_size: 32
  iterations: 2000
schedule:
  kind: constant_then_linear
  constant_steps: 1000
loss:
  zero_root_orientation: true
eval:
  every: 500
  windows: 512
  future_frames: 25
run:
  out_dir: runs/cmu_smpl/erd_residual
  seed: 0
  num_threads: 1
