store: bundled sample (sample_data/cmu_smpl.h5)
split: train
sequences: 90
frames: 18110
components: 8
reg_covar: 0.04
seed: 0
