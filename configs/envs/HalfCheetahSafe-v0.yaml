# CMBPO Table II: alpha_0 0.3 and h_0 5 on HalfCheetahSafe; the authors' 15,000 initial real samples.
cmbpo:
  agent: {alpha0: 0.3, initial_horizon: 5}
