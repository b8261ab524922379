"""Learned planners: reward models, gymnasium environments, DRL agents and trainers."""
