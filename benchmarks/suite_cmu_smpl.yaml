# The seed thesis's comparison (its Tables 6-9, Figures 39-40) on the bundled CMU -> SMPL sample:
#   shapecast benchmark --config benchmarks/suite_cmu_smpl.yaml
# Every network of the model registry is trained here only briefly (the whole suite took 7.5 min on
# 2 shared CPU cores, at most ~15 under heavy load): the thesis trained 3 x 512 RNNs for 22000 steps (configs/thesis/);
# this suite keeps each architecture, its input type and loss, with smaller hidden sizes and a few
# hundred Adam steps, so the ranking it shows is that of short training on 11k frames, not the
# thesis's. The test protocol is the thesis's: 1000 seeded windows per action, 50 observed + 50
# predicted frames at 25 fps; training uses windows of 50 + 50 frames as the thesis (29 of the 72
# training sequences are that long).
name: "Thesis comparison on the bundled CMU SMPL sample (brief training)"
data: src/shapecast/sample_data/cmu_smpl.h5
protocol: thesis1000
horizons_ms: [80, 160, 320, 400, 560, 1000, 2000]
out_dir: docs/results/cmu_smpl
runs_dir: runs/benchmark_cmu_smpl
baselines: [zero_velocity, constant_velocity]
renders: 1
train:
  data:
    train_split: train
    val_split: test
    past_frames: 50
    future_frames: 50
    weighting: sequence
  optim:
    optimizer: adam
    lr: 2.0e-3
    weight_decay: 5.0e-5  # thesis Table 4
    batch_size: 32
    iterations: 300
  schedule:
    kind: constant_then_linear  # thesis 5.1.4: constant, then linear decay to 0
    constant_steps: 150
  loss:
    zero_root_orientation: true  # thesis 4.4.2.1
  eval:
    every: 100000  # one validation, at the end
    windows: 128
    future_frames: 50
  run:
    seed: 0
    num_threads: 1
    log_every: 20
models:
  - label: martinez
    model: {name: martinez, cell: gru, hidden_size: 256, num_layers: 1}
    train: {optim: {clip_grad_norm: 5.0}}
  - label: srivastava
    model: {name: srivastava, cell: lstm, hidden_size: 128, num_layers: 2, input_type: repeated, future_frames: 50}
  - label: erd_residual
    model: {name: erd_residual, cell: gru, hidden_size: 128, num_layers: 2, input_type: repeated, future_frames: 50}
  - label: erd
    model: {name: erd, cell: gru, hidden_size: 128, num_layers: 2, input_type: repeated, future_frames: 50}
  - label: simple_residual
    model: {name: simple_residual, cell: lstm, hidden_size: 128, num_layers: 2, input_type: repeated, future_frames: 50}
  - label: dct_mlp
    model: {name: dct_mlp, output_frames: 25, num_blocks: 48}
    train: {data: {time_reversal: true}, optim: {optimizer: adamw, weight_decay: 1.0e-4}}
  # The pretrained checkpoints shipped in the package (trained by configs/cmu_smpl/*.yaml),
  # loaded, not trained: what longer training of the same networks gives on the same test.
  - label: dct_mlp_bundled
    model: {name: dct_mlp}
    checkpoint: src/shapecast/checkpoints/dct_mlp_cmu_smpl.pt
  - label: martinez_bundled
    model: {name: martinez}
    checkpoint: src/shapecast/checkpoints/martinez_cmu_smpl.pt
