"""Reproduction campaigns: the paper's figures and tables as resumable sets of seeded trials
(:mod:`~rllib_damarl.campaign.trials`), run in parallel (:mod:`~rllib_damarl.campaign.runner`) and
reported against the paper's claims (:mod:`~rllib_damarl.campaign.report`). ``damarl campaign``
is the command line."""
