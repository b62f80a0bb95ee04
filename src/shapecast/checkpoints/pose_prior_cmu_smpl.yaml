store: bundled sample (sample_data/cmu_smpl.h5)
split: train
sequences: 72
frames: 11214
components: 8
reg_covar: 0.04
seed: 0
