# Paper (Liu, Wang, Yang), Sec. 5, case 1 -- the two-link arm of Table I /
# Eq. (45) tracking y1d = 0.4 sin(pi t) + 0.4 cos(pi t), y2d = 0.6 sin(pi t) +
# 0.6 cos(pi t) under the Sec. 5 disturbance, limits [-16, +15] N m -- with law
# `anticipating`: the proposed law (gains of config/recommended.yaml, which
# satisfy Lemma 1: `tdectl check-gains --config anticipating`) tracking a
# reference planned ahead of the saturation from a demand model it learns
# online (core/controllers/anticipating.py).  L = 1 ms, T = 10 s.
/**:
  ros__parameters:
    joints: [joint1, joint2]
    control_period: 0.001
    law: anticipating
    limits:
      effort_min: [-16.0, -16.0]
      effort_max: [15.0, 15.0]
    gains:
      mbar: [0.25, 0.035]
      k1: [2.0, 2.0]
      k2: [20.0, 20.0]
      p1: [2.0, 2.0]
      p2: [260.0, 260.0]
      j: [50.0, 50.0]
      beta: 0.01
      mu: 0.8
      sigma: 20.0
      theta0: [0.01, 0.01]
    options:
      compensation: derived
      observer: true
      aux_system: full
      adaptive: true
      velocity_source: difference
      integration: exact
      u_prev: measured
    anticipation:
      grid: 0.01
      horizon: 1.2
      replan_period: 0.05
      install_delay: 0.02
      first_plan: 0.5
      min_data: 1.1
      memory_periods: 2.0
      max_memory: 20.0
      max_harmonics: 8
      lead: 0.3
      max_model_error: 0.03
      deadband: 2.0
      margin: 0.005
      max_deviation: 1.0
      accel_weight: 1.0e-8
      jerk_weight: 1.0e-9
      terminal_weight: 0.3
      terminal_time: 0.3
      inertia_weight: 1.0e-3
      extrapolate: true
      learn_inertia: true
    reference:
      type: sinusoid
      offset: [0.0, 0.0]
      sin_amplitude: [0.4, 0.6]
      cos_amplitude: [0.4, 0.6]
      omega: [3.141592653589793, 3.141592653589793]
    disturbance:
      type: paper_simulation
      scale: 1.0
    plant:
      model: two_link
      gravity: corrected
      friction: position
      masses: [2.0, 0.85]
      lengths: [0.38, 0.31]
      g: 9.8
      friction_coeff: 0.02
    simulation:
      duration: 10.0
      q0: [0.55, 0.55]
      qd0: [0.0, 0.0]
