name: salsa42
description: >-
  The 42-joint rig of the CMU subject 60 salsa BVH files (hip, abdomen, chest, neck, head, eyes,
  l/rCollar, l/rShldr, l/rForeArm, l/rHand with two joints per finger, l/rButtock, l/rThigh,
  l/rShin, l/rFoot), in metres. It has one spine joint fewer than SMPL: SMPL's spine2 keeps its
  rest pose relative to spine1, which takes the abdomen (abdomen -> chest spans SMPL's
  spine1 -> spine3); no toe joint: SMPL's foot takes the foot's end site.
up: y
length_unit_m: 1.0
joints:
  pelvis: hip
  left_hip: lThigh
  right_hip: rThigh
  spine1: abdomen
  left_knee: lShin
  right_knee: rShin
  left_ankle: lFoot
  right_ankle: rFoot
  spine3: chest
  left_foot: lFoot_end
  right_foot: rFoot_end
  neck: neck
  left_collar: lCollar
  right_collar: rCollar
  head: head
  left_shoulder: lShldr
  right_shoulder: rShldr
  left_elbow: lForeArm
  right_elbow: rForeArm
  left_wrist: lHand
  right_wrist: rHand
  left_hand: lMid1
  right_hand: rMid1
