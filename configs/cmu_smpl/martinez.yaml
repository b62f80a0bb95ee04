# Martinez residual seq2seq sized for the bundled CMU sample on a CPU: one GRU layer of 256 (the
# published 1024 runs ~8x slower and overfits 11k training frames), residual velocities, decoder
# fed its own predictions, action one-hot (MA), Adam instead of the paper's SGD for a short run.
model:
  name: martinez
  cell: gru
  hidden_size: 256
  num_layers: 1
data:
  store: src/shapecast/sample_data/cmu_smpl.h5
  train_split: train
  val_split: test
  past_frames: 50
  future_frames: 25
  weighting: sequence
  use_actions: true
optim:
  optimizer: adam
  lr: 1.0e-3
  batch_size: 32
  iterations: 3000
  clip_grad_norm: 5.0
schedule:
  kind: constant_then_linear
  constant_steps: 1500
loss:
  zero_root_orientation: true
eval:
  every: 250
  windows: 512
  future_frames: 25
run:
  out_dir: runs/cmu_smpl/martinez
  seed: 0
  num_threads: 1
