"""Planning: one CEM core with pluggable elite rules, random shooting, and model rollouts."""
