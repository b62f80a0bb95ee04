# The gate every conversion passes before it is written (shapecast.retarget.gate): the converted
# body against the source's, medians over the frames. A user's file given with --gate overrides
# any of these keys.
trunk_deg: 20.0        # hip centre -> chest line of the converted body against the source's
head_height: 0.15      # head above the feet, converted against the source's at SMPL size (fraction)
limb_deg: 10.0         # limb bones' directions, mean over bones and frames
root_path_cm: 5.0      # hip centre path against the source's at SMPL size, largest horizontal difference
