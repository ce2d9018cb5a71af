# More bodies, beside those every install has (src/dpa_sim/dpa_sim/bodies.yaml: vanilla,
# bigleg and backward for halfcheetah; vanilla, bigthigh and bigtorso for hopper and
# walker2d; vanilla, biglegs and heavytorso for ant). dpa_sim.morphology says what each edit does; the names
# are the parts of the robot's Gymnasium model (an unknown one is refused with the list).
# A geom's length/radius multiplies its capsule's half-length/radius.
# move_children: a thigh/shin/foot/torso also moves its centre and child bodies outward,
# so the limb stays attached end to end (BigLeg does not: it grows around its centre).
# run_direction: 1 (default) rewards running forward, -1 backward: a task is a body and an
# objective.
bodies:
  halfcheetah:
    longlegs:
      description: all leg segments 20% longer, limbs kept attached
      move_children: true
      geoms:
        bthigh: {length: 1.2}
        bshin: {length: 1.2}
        bfoot: {length: 1.2}
        fthigh: {length: 1.2}
        fshin: {length: 1.2}
        ffoot: {length: 1.2}
    bigfoot:
      description: feet 50% longer and 25% thicker, nothing moved
      geoms:
        bfoot: {length: 1.5, radius: 1.25}
        ffoot: {length: 1.5, radius: 1.25}
  hopper:
    backward:
      description: the vanilla hopper, rewarded for hopping backward
      run_direction: -1.0
    moon:
      description: the vanilla hopper under the Moon's gravity
      gravity: [0.0, 0.0, -1.62]
