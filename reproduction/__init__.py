"""Reproduction campaigns (repository tooling, not in the wheel): the paper's figures and tables
as resumable sets of seeded trials (:mod:`~reproduction.trials`), run in parallel
(:mod:`~reproduction.scheduler`) and reported against the paper's claims (:mod:`~reproduction.report`).
``python -m reproduction`` is the command line; ``reproduction/experiments/`` holds the one-off studies."""
