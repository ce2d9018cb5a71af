# Extra cheetah bodies, beside the built-in presets `vanilla` and `bigleg`.
# A segment scale multiplies a capsule's half-length (length) and radius (radius).
# move_children: a thigh/shin/foot/torso also moves its centre and child bodies outward,
# so the limb stays attached end to end (BigLeg does not: it grows around its centre).
# run_direction: 1 (default) rewards running forward, -1 backward: a task is a body and an
# objective.
morphologies:
  longlegs:
    description: all leg segments 20% longer, limbs kept attached
    move_children: true
    segments:
      bthigh: {length: 1.2}
      bshin: {length: 1.2}
      bfoot: {length: 1.2}
      fthigh: {length: 1.2}
      fshin: {length: 1.2}
      ffoot: {length: 1.2}
  bigfoot:
    description: feet 50% longer and 25% thicker, nothing moved
    segments:
      bfoot: {length: 1.5, radius: 1.25}
      ffoot: {length: 1.5, radius: 1.25}
  backward:
    description: the vanilla body, rewarded for running backward (the objective is the task)
    run_direction: -1.0
