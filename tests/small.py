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
SMALL_VISUAL = [  # cap-visual on Car-Racing in seconds: a tiny latent model and planner, 4-decision episodes
    "agent.model.depth=4",
    "agent.model.belief=8",
    "agent.model.state=4",
    "agent.model.hidden=8",
    "agent.model.ensemble_hidden=8",
    "agent.random_episodes=1",
    "agent.train_steps=1",
    "agent.batch=2",
    "agent.chunk=3",
    "agent.planner.samples=8",
    "agent.planner.elites=2",
    "agent.planner.iterations=1",
    "agent.planner.horizon=2",
    "env_kwargs.max_frames=8",
]
