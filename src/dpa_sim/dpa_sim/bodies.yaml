# The bodies every install has, per robot; a morphology_file adds more in the same format
# (dpa_sim.morphology says what each edit does). Each robot's `vanilla` is its Gymnasium v5
# env unchanged. The big-part bodies follow gym-extensions (Henderson et al.): a part's
# capsule x1.25 in length and radius, grown about its centre, nothing moved.
bodies:
  halfcheetah:
    vanilla:
      description: Gymnasium HalfCheetah-v5, unchanged
    bigleg:
      description: "gym-extensions HalfCheetahBigLeg: shin capsules x1.25, nothing moved"
      geoms:
        bshin: {length: 1.25, radius: 1.25}
        fshin: {length: 1.25, radius: 1.25}
    backward:
      description: the vanilla body, rewarded for running backward (a task is a body and an objective)
      run_direction: -1.0
  hopper:
    vanilla:
      description: Gymnasium Hopper-v5, unchanged
    bigthigh:
      description: "gym-extensions HopperBigThigh: the thigh capsule x1.25, nothing moved"
      geoms:
        thigh_geom: {length: 1.25, radius: 1.25}
    bigtorso:
      description: "gym-extensions HopperBigTorso: the torso capsule x1.25, nothing moved"
      geoms:
        torso_geom: {length: 1.25, radius: 1.25}
  walker2d:
    vanilla:
      description: Gymnasium Walker2d-v5, unchanged
    bigthigh:
      description: "gym-extensions Walker2dBigThigh: both thigh capsules x1.25, nothing moved"
      geoms:
        thigh_geom: {length: 1.25, radius: 1.25}
        thigh_left_geom: {length: 1.25, radius: 1.25}
    bigtorso:
      description: "gym-extensions Walker2dBigTorso: the torso capsule x1.25, nothing moved"
      geoms:
        torso_geom: {length: 1.25, radius: 1.25}
  ant:
    vanilla:
      description: Gymnasium Ant-v5, unchanged
    biglegs:
      description: the four upper leg capsules x1.25, nothing moved
      geoms:
        left_leg_geom: {length: 1.25, radius: 1.25}
        right_leg_geom: {length: 1.25, radius: 1.25}
        back_leg_geom: {length: 1.25, radius: 1.25}
        rightback_leg_geom: {length: 1.25, radius: 1.25}
    heavytorso:
      description: the torso's mass and inertia x2
      masses:
        torso: 2.0
