name: cmu_asf
description: >-
  CMU ASF/AMC skeletons (bones root, lhipjoint, lfemur, ltibia, lfoot, ltoes, ..., lowerback,
  upperback, thorax, lowerneck, upperneck, head, lclavicle, lhumerus, lradius, lwrist, lhand,
  lfingers, lthumb). A joint carries its bone's rotation and sits at the bone's start, so the
  names are those of the CMU-38 skeleton (which is a CMU ASF skeleton) and so is the map.
base: cmu38
up: y
