"""Evaluation in simulation: library agents by name, experiments, results tables, MESH-adapt selection."""
