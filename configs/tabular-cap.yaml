# Tabular CAP (CAP paper, Algorithm 1 with the LP of Eq. 5). Keys as in `prudent config tabular-cap`.
# One CAP iteration is `agent.samples` real steps; 310 episodes of 50 steps = 500 random + 30 x 500.
episodes: 310
agent:
  samples: 500
  initial_samples: 500
  episode_length: 50
