"""Evaluation: the harness that scores every planner alike, the runner, results store and reports."""
