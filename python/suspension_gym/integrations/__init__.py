"""Adapters to other libraries: Stable-Baselines3's VecEnv (:mod:`.sb3`), Minari datasets
(:mod:`.minari`) and Ray RLlib (:mod:`.rllib`). Each needs its extra."""
