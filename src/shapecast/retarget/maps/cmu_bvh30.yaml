name: cmu_bvh30
description: >-
  The 30-joint rig of the CMU BVH conversions (Hips, LHipJoint, LeftUpLeg, ..., LowerBack, Spine,
  Spine1, Neck, Neck1, Head, LeftShoulder, LeftArm, LeftForeArm, LeftHand, LeftFingerBase, LFingers,
  LThumb). Lengths in CMU ASF units (1/0.45 inch). Its LeftHand sits on the wrist and turns the
  zero-length LeftFingerBase, which turns LFingers: SMPL's wrist takes LeftFingerBase (both turns).
up: y
length_unit_m: 0.056444444444444444
joints:
  pelvis: Hips
  left_hip: LeftUpLeg
  right_hip: RightUpLeg
  spine1: LowerBack
  left_knee: LeftLeg
  right_knee: RightLeg
  spine2: Spine
  left_ankle: LeftFoot
  right_ankle: RightFoot
  spine3: Spine1
  left_foot: LeftToeBase
  right_foot: RightToeBase
  neck: Neck1
  left_collar: LeftShoulder
  right_collar: RightShoulder
  head: Head
  left_shoulder: LeftArm
  right_shoulder: RightArm
  left_elbow: LeftForeArm
  right_elbow: RightForeArm
  left_wrist: LeftFingerBase
  right_wrist: RightFingerBase
  left_hand: LFingers
  right_hand: RFingers
