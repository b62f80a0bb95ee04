suite:
  name: Thesis comparison on the bundled CMU SMPL sample (brief training)
  data: src/shapecast/sample_data/cmu_smpl.h5
  protocol: thesis1000
  horizons_ms: [80, 160, 320, 400, 560, 1000, 2000]
  out_dir: docs/results/cmu_smpl
  runs_dir: runs/benchmark_cmu_smpl
  baselines: [zero_velocity, constant_velocity]
  renders: 1
  train:
    data: {train_split: train, val_split: test, past_frames: 50, future_frames: 50,
      weighting: sequence}
    optim: {optimizer: adam, lr: 0.002, weight_decay: 5.0e-05, batch_size: 32, iterations: 300}
    schedule: {kind: constant_then_linear, constant_steps: 150}
    loss: {zero_root_orientation: true}
    eval: {every: 100000, windows: 128, future_frames: 50}
    run: {seed: 0, num_threads: 1, log_every: 20}
  models:
  - label: martinez
    model: {name: martinez, cell: gru, hidden_size: 256, num_layers: 1}
    train:
      optim: {clip_grad_norm: 5.0}
  - label: srivastava
    model: {name: srivastava, cell: lstm, hidden_size: 128, num_layers: 2, input_type: repeated,
      future_frames: 50}
  - label: erd_residual
    model: {name: erd_residual, cell: gru, hidden_size: 128, num_layers: 2, input_type: repeated,
      future_frames: 50}
  - label: erd
    model: {name: erd, cell: gru, hidden_size: 128, num_layers: 2, input_type: repeated,
      future_frames: 50}
  - label: simple_residual
    model: {name: simple_residual, cell: lstm, hidden_size: 128, num_layers: 2, input_type: repeated,
      future_frames: 50}
  - label: dct_mlp
    model: {name: dct_mlp, output_frames: 25, num_blocks: 48}
    train:
      data: {time_reversal: true}
      optim: {optimizer: adamw, weight_decay: 0.0001}
  - label: dct_mlp_bundled
    model: {name: dct_mlp}
    checkpoint: src/shapecast/checkpoints/dct_mlp_cmu_smpl.pt
  - label: martinez_bundled
    model: {name: martinez}
    checkpoint: src/shapecast/checkpoints/martinez_cmu_smpl.pt
  split: test
  batch_size: 256
command: shapecast benchmark --config benchmarks/suite_cmu_smpl.yaml
argv: [.venv/bin/shapecast, benchmark, --config, benchmarks/suite_cmu_smpl.yaml, --retrain]
models:
- {label: martinez, source: trained into runs/benchmark_cmu_smpl/martinez, steps: 300,
  train_s: 42.53994833300021, params: 271944, checkpoint: runs/benchmark_cmu_smpl/martinez/last.pt}
- {label: srivastava, source: trained into runs/benchmark_cmu_smpl/srivastava, steps: 300,
  train_s: 81.47238658999777, params: 725136, checkpoint: runs/benchmark_cmu_smpl/srivastava/last.pt}
- {label: erd_residual, source: trained into runs/benchmark_cmu_smpl/erd_residual,
  steps: 300, train_s: 42.472717360997194, params: 249800, checkpoint: runs/benchmark_cmu_smpl/erd_residual/last.pt}
- {label: erd, source: trained into runs/benchmark_cmu_smpl/erd, steps: 300, train_s: 43.26777940800093,
  params: 249800, checkpoint: runs/benchmark_cmu_smpl/erd/last.pt}
- {label: simple_residual, source: trained into runs/benchmark_cmu_smpl/simple_residual,
  steps: 300, train_s: 31.6224378889965, params: 244808, checkpoint: runs/benchmark_cmu_smpl/simple_residual/last.pt}
- {label: dct_mlp, source: trained into runs/benchmark_cmu_smpl/dct_mlp, steps: 300,
  train_s: 49.28516918400055, params: 139824, checkpoint: runs/benchmark_cmu_smpl/dct_mlp/last.pt}
- {label: dct_mlp_bundled, source: loaded src/shapecast/checkpoints/dct_mlp_cmu_smpl.pt,
  steps: 1200, train_s: 0.0, params: 140424, checkpoint: src/shapecast/checkpoints/dct_mlp_cmu_smpl.pt}
- {label: martinez_bundled, source: loaded src/shapecast/checkpoints/martinez_cmu_smpl.pt,
  steps: 1500, train_s: 0.0, params: 272544, checkpoint: src/shapecast/checkpoints/martinez_cmu_smpl.pt}
train_s: 291.4
total_s: 377.1
