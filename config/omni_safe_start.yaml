# Phantom Omni: a conservative first run on hardware (waist and elbow, shoulder
# held by hand or a fixture).  Torque limits from the OpenHaptics
# CommandJointTorque sample's clamp {200, 350, 200} mN m: +-0.20 N m for the
# waist and the elbow (+-0.35 N m would be the shoulder's).  Gentle gains, a
# small Mbar (Lemma 1 holds on the simulated Omni: rho <= 0.84), a slow small
# reference about the start pose, no disturbance, no adaptive compensation.
# Combine with a preset: --params-file config/omni_safe_start.yaml
#   --params-file config/presets/<driver>.yaml
/**:
  ros__parameters:
    joints: [waist, elbow]
    control_period: 0.001
    law: proposed
    limits:
      effort_min: [-0.20, -0.20]
      effort_max: [0.20, 0.20]
    gains:
      mbar: [0.0003, 0.0002]
      k1: [5.0, 5.0]
      k2: [20.0, 20.0]
      p1: [5.0, 5.0]
      p2: [0.1, 0.1]
      j: [50.0, 50.0]
      beta: 0.02
      mu: 0.5
      sigma: 20.0
      theta0: [0.0, 0.0]
    options:
      compensation: none
      observer: true
      aux_system: full
      adaptive: false
      velocity_source: difference
      accel_filter_hz: 50.0
      integration: exact
      u_prev: applied
    reference:
      type: sinusoid
      offset: [0.0, 0.2]
      sin_amplitude: [0.1, 0.1]
      cos_amplitude: [0.0, 0.0]
      omega: [1.0, 1.0]
    disturbance:
      type: none
      scale: 1.0
    plant:
      model: omni
      friction: velocity
      friction_coeff: 0.002
      g: 9.81
      omni_parameter_set: omni_scaled
      omni_inertia_scale: 1.0
      omni_locked_angles: [0.0, 0.5, 0.0]
    simulation:
      duration: 10.0
      q0: [0.0, 0.2]
      qd0: [0.0, 0.0]
    safety:
      joint_state_timeout: 0.05
      # a hand-held stylus moves the base joints well below this; a faster sample
      # is an encoder glitch or wrap
      max_joint_speed: [20.0, 20.0]
