# CMBPO Table II: alpha_0 0.3 and h_0 5 on HalfCheetahSafe (alpha_0 x 50,000: the authors' 15,000 real samples in the first batch).
cmbpo:
  agent: {alpha0: 0.3, initial_horizon: 5}
