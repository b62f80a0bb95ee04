name: cmu38
description: >-
  The 38-joint CMU skeleton of the exponential-map text files (Li et al. 2018). Each joint carries
  the rotation of the CMU ASF bone of its name and sits at that bone's start. The wrist of SMPL
  takes lhand (so the forearm twist of lwrist and the hand flexion of lhand both reach it); the
  SMPL neck takes upperneck, so lowerneck's bend is the compromise of SMPL's spine3 -> neck bone.
up: y
joints:
  pelvis: root
  left_hip: lfemur
  right_hip: rfemur
  spine1: lowerback
  left_knee: ltibia
  right_knee: rtibia
  spine2: upperback
  left_ankle: lfoot
  right_ankle: rfoot
  spine3: thorax
  left_foot: ltoes
  right_foot: rtoes
  neck: upperneck
  left_collar: lclavicle
  right_collar: rclavicle
  head: head
  left_shoulder: lhumerus
  right_shoulder: rhumerus
  left_elbow: lradius
  right_elbow: rradius
  left_wrist: lhand
  right_wrist: rhand
  left_hand: lfingers
  right_hand: rfingers
