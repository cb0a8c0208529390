"""Settings that make a test's MPC run take a second or two: a tiny model and planner."""

SMALL_MPC = [
    "agent.random_episodes=1",
    "agent.planner.samples=24",
    "agent.planner.elites=6",
    "agent.planner.iterations=2",
    "agent.planner.horizon=4",
    "agent.dynamics.hidden=[16]",
    "agent.dynamics.max_epochs=3",
]
SHORT_TOY = "env_kwargs={max_episode_steps: 20}"  # toy episodes of 20 steps
