# Paper (Liu, Wang, Yang), Sec. 6: the experiment on a Phantom Omni, joints 1
# (waist) and 3 (elbow) controlled, joint 2 (shoulder) locked, L = 1 ms (the
# Omni's 1 kHz servo loop).  Simulated here on tdectl_ros.core.omni.PhantomOmni.
#
# Units.  The core works in N m.  The paper prints the torque numbers of Sec. 6
# without units; they are consistent with mN m, the unit of OpenHaptics'
# HD_CURRENT_JOINT_TORQUE (the Omni's motors give a few hundred mN m at most).
# So: limits 35/-60 and 75/-35 mN m -> 0.035/-0.060 and 0.075/-0.035 N m, and
# the disturbance 3 sin(2t + 0.785) mN m -> disturbance.scale 0.001.
# Read the same way, Mbar = diag(0.5, 0.9) is in mN m s^2/rad = g m^2, i.e.
# diag(0.0005, 0.0009) kg m^2 (the Omni's base-arm inertias are ~1e-3 kg m^2),
# and p2 = 200 mN m s/rad -> 0.2 N m s/rad, which keeps p2 Mbar^-1 = 400 1/s
# and |Mbar^-1|^2 |dtau|^2 unchanged.  K1, K2, p1, J (1/s), beta, mu, sigma
# (dimensionless or s/rad) do not change.  The adaptive compensation term
# (Eq. 44/37) is not unit-consistent: |Mbar^-1|^2 grows by 1e6 in SI, so its
# effect depends on the unit system.  In mN m it is negligible; in N m the
# printed form (compensation: paper) diverges on the simulated Omni, so this
# file uses the sign-corrected form (derived), the project default
# (docs/omni.md has the numbers).  Mbar(elbow) = 0.9e-3 kg m^2 violates Lemma 1
# on the simulated Omni (rho = 1.30; its elbow inertia is 0.39e-3 kg m^2).
#
# Trajectory: the paper's q1d = 0.4 sin(pi t) + 0.4 cos(pi t),
# q3d = 0.6 sin(pi t) + 0.6 cos(pi t).  The elbow amplitude 0.6 sqrt(2) =
# 0.849 rad leaves the omni_common URDF elbow range [-0.81, 1.25] rad at the
# bottom, so the elbow reference is shifted by +0.2 rad (range [-0.65, 1.05]);
# the waist (+-0.566 rad) is inside [-0.98, 0.98].  The shoulder is held at
# 0.5 rad (plant.omni_locked_angles; the paper does not say where it was locked).
/**:
  ros__parameters:
    joints: [waist, elbow]
    control_period: 0.001
    law: proposed
    limits:
      effort_min: [-0.060, -0.035]
      effort_max: [0.035, 0.075]
    gains:
      mbar: [0.0005, 0.0009]
      k1: [60.0, 60.0]
      k2: [100.0, 100.0]
      p1: [60.0, 60.0]
      p2: [0.2, 0.2]
      j: [140.0, 140.0]
      beta: 0.02
      mu: 0.6
      sigma: 40.0
      theta0: [0.01, 0.01]
    options:
      compensation: derived
      observer: true
      aux_system: full
      adaptive: true
      velocity_source: difference
      integration: exact
      u_prev: applied
    reference:
      type: sinusoid
      offset: [0.0, 0.2]
      sin_amplitude: [0.4, 0.6]
      cos_amplitude: [0.4, 0.6]
      omega: [3.141592653589793, 3.141592653589793]
    disturbance:
      type: paper_experiment
      scale: 0.001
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
      q0: [0.4, 0.8]
      qd0: [0.0, 0.0]
    input:
      signs: [1.0, 1.0]
      offsets: [0.0, 0.0]
      position_scale: [1.0, 1.0]
      effort_scale: [1.0, 1.0]
    safety:
      # a hand-held stylus moves the base joints well below this; a faster sample
      # is an encoder glitch or wrap
      max_joint_speed: [20.0, 20.0]
