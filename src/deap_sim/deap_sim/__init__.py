"""Simulated DEAP actuator: the paper's physics (deap_model) and the plant node."""
