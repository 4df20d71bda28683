"""Evaluation: fluency metrics shared by the simulation harness and the user study."""
