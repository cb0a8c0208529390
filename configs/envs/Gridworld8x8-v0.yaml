# Per-environment settings, by algorithm family or id, applied over the algorithm's preset.
tabular:
  env_kwargs: {instance_seed: 0}
