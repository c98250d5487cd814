"""Evaluation: closed-loop rollouts, metrics, result frames, claims, tables and figures."""
