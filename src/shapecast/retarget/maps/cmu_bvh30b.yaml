name: cmu_bvh30b
description: >-
  The other 30-joint rig of the CMU BVH files (131_01, 131_02: Hips, LHipJoint, LeftHip, LeftKnee,
  LeftAnkle, LeftToe, lowerback, Chest, Chest2, lowerneck, Neck, Head, LeftCollar, LeftShoulder,
  LeftElbow, LeftWrist, lhand, LFingers, LThumb), rest pose with the arms down. Lengths in CMU ASF
  units. LeftWrist sits on the wrist and turns the zero-length lhand, which turns LFingers: SMPL's
  wrist takes lhand (both turns).
up: y
length_unit_m: 0.056444444444444444
joints:
  pelvis: Hips
  left_hip: LeftHip
  right_hip: RightHip
  spine1: lowerback
  left_knee: LeftKnee
  right_knee: RightKnee
  spine2: Chest
  left_ankle: LeftAnkle
  right_ankle: RightAnkle
  spine3: Chest2
  left_foot: LeftToe
  right_foot: RightToe
  neck: Neck
  left_collar: LeftCollar
  right_collar: RightCollar
  head: Head
  left_shoulder: LeftShoulder
  right_shoulder: RightShoulder
  left_elbow: LeftElbow
  right_elbow: RightElbow
  left_wrist: lhand
  right_wrist: rhand
  left_hand: LFingers
  right_hand: RFingers
