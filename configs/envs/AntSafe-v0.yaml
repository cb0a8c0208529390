# CMBPO Table II: alpha_0 0.4 and h_0 5 on AntSafe.
cmbpo:
  agent: {alpha0: 0.4, initial_horizon: 5}
