"""Learning the policy library: behaviour cloning (:mod:`mesh.learn.bc`), MaxEnt IRL
(:mod:`mesh.learn.irl`), PPO (:mod:`mesh.learn.ppo`) and the training pipeline; the trained
networks and their files are in :mod:`mesh.policies`.
"""
