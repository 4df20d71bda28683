"""Learning the policy library: behaviour cloning (:mod:`mesh.learn.bc`), MaxEnt IRL
(:mod:`mesh.learn.irl`) and the on-disk artefact layout (:mod:`mesh.learn.artifacts`).

Submodules import torch lazily; importing this package stays cheap.
"""
