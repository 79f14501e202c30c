# Two-segment leg with pulley, stance phase: 000 §IV-A (eq. 9-13), Problem 1 (eq. 8).
# `modal-jump design two-segment` matches zeta_1 = (m_l, k2/k1); the paper's answer is (0, 1).
# Schema: modal_jump.core.design.TwoSegmentFile (type, unit and allowed range of every field:
# TwoSegmentFile.describe()); unknown keys are refused.
leg:
  m_t: 1.2      # trunk mass at the hip [kg] (000 §V-B: "about 1.2 kg")
  m_l: 0.05     # mass of each segment [kg] (000 §V-B: thigh 0.06, shank 0.04)
  l: 0.1        # segment length [m] (not given in 000; our choice)
  k1: 2.0       # hip spring [N m/rad] (000 §V-B)
  k2: 2.0       # pulley spring [N m/rad] (000 §V-B)
  g: 9.81       # [m/s^2]
design:
  start:        # generic starting point of the Gauss-Newton iteration (000 appendix)
    m_l: 0.3        # [kg]
    k2/k1: 1.75     # [-]
  workspace:    # configuration set Q: polar angle x1 x knee angle q3 = q2 - q1
    polar_range_deg: [-30.0, 30.0]
    knee_range_deg: [20.0, 120.0]
    n_polar: 5
    n_knee: 5
  gamma: 1.0        # step length of the appendix, (0, 1]
  tol: 1.0e-10      # relative step tolerance
  max_iter: 50
