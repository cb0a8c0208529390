# CMBPO Table II: alpha_0 0.2 and h_0 7 on AntCircle (every version).
cmbpo:
  agent: {alpha0: 0.2, initial_horizon: 7}
