# The RCE paper's ensembles have 5 members for the Car robot (4 for Point), for every MPC agent.
mpc:
  agent:
    dynamics: {members: 5, elites: 5}
