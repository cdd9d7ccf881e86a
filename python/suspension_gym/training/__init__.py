"""Training: SB3's PPO, SAC and TD3 and CMA-ES (:mod:`.cmaes`), from scratch or as a residual on a
law, exported as a policy file the benchmark loads (:mod:`.train`; ``python -m
suspension_gym.train``)."""
