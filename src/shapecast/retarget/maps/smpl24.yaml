name: smpl24
description: >-
  SMPL-24 under its own joint names (pelvis, left_hip, ..., right_hand), as `shapecast export`
  writes BVH: every SMPL joint takes the rig joint of its name. Its rest pose is SMPL's own
  T-pose, the reference of canonical SMPL: the trunk's reference is the rest pose, so an exported
  motion converts back to itself.
up: y
reference: rest
joints:
  pelvis: pelvis
  left_hip: left_hip
  right_hip: right_hip
  spine1: spine1
  left_knee: left_knee
  right_knee: right_knee
  spine2: spine2
  left_ankle: left_ankle
  right_ankle: right_ankle
  spine3: spine3
  left_foot: left_foot
  right_foot: right_foot
  neck: neck
  left_collar: left_collar
  right_collar: right_collar
  head: head
  left_shoulder: left_shoulder
  right_shoulder: right_shoulder
  left_elbow: left_elbow
  right_elbow: right_elbow
  left_wrist: left_wrist
  right_wrist: right_wrist
  left_hand: left_hand
  right_hand: right_hand
