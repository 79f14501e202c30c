# Three-segment pantograph leg: 000 §IV-B (eq. 20-24) and the invariance simulation §V-A.
# Derived, not configurable: l2 = l1 + l3 (linear polar angle), I2c = m2 l2^2 / 12 (uniform rod;
# 000 prints m2/l2^2/12), I1c = I3c.
# Schema: modal_jump.core.design.PantographFile (type, unit and allowed range of every field:
# PantographFile.describe()); unknown keys are refused; invariance: may be left out (defaults).
leg:
  m_t: 0.5      # trunk mass [kg]
  m1: 0.1       # thigh [kg]
  m2: 0.2       # shank [kg]
  l1: 0.05      # thigh length [m]
  l3: 0.05      # foot length [m]
  k_lin: 1.75   # [N m/rad]
  k_cub: 0.5    # [N m/rad^3]  (Problem 1 is the linear case 000 §IV-B-1: k_cub = 0 there)
  beta: 1.0     # hip/knee coupling q3 = beta (q2 - q1), in (0, 2)
  g: 9.81       # [m/s^2]
design:
  start:        # generic starting point; m3 is then fixed by the gravity condition (eq. 24)
    I1c+I3c: 2.0e-4   # [kg m^2]
    alpha: 2.0        # [-]
    m3: 0.05          # [kg]
  workspace:    # polar angle x1 x knee angle q3 = beta (q2 - q1)
    polar_range_deg: [-30.0, 30.0]
    knee_range_deg: [20.0, 120.0]
    n_polar: 5
    n_knee: 5
  gamma: 1.0
  tol: 1.0e-10
  max_iter: 50
invariance:     # 000 §V-A, Fig. 4
  equilibrium_deg: 30.0     # radial modal coordinate of the static equilibrium [deg]
  deflection_deg: -15.0     # initial deflection along the radial mode [deg]
  duration: 2.0             # simulated time [s]
  mismatch_factor: 1.5      # case #2: alpha = factor * beta / (2 - beta)
  rtol: 1.0e-10
  atol: 1.0e-12
