"""Reading trained runs: greedy evaluation and cross-play from checkpoints (``evaluation``), test
delays (``robustness``), learning-curve plots (``plotting``) and the statistics (``stats``)."""
