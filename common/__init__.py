"""The library the numbered stages share, by concern (a sub-package imports only those above it):

paper.py    every number taken from the paper, with its source, and CHOICES for every gap in it
io.py       atomic writes, run directories, one-line stage errors, figures
cli.py      one command line for every stage: a config dataclass, validated once
sweep.py    declared experiments (experiments/*.toml) run as jobs through submitit
sim/        the simulator: robot and scenes, bilateral controller, the scripted operator, tasks' checks
learn/      learning: window datasets, models and checkpoints, training plumbing, latent analysis, chunking
evaluate/   evaluation: closed-loop rollouts, metrics, result frames, claims, tables and figures
"""
