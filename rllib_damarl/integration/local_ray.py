"""The embedded Ray that ``damarl train``, the demo, campaign trials, experiments and tests start.

It is always a *new* local instance (``address="local"``). A bare ``ray.init()`` would instead join
the latest cluster that ``ray start`` or ``ray.cluster_utils.Cluster`` started on this machine, and
then fail on ``num_cpus`` ("When connecting to an existing cluster, num_cpus and num_gpus must not
be provided") or run on someone else's cluster. To use a running cluster, pass its address
(``--address auto``) instead.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

START_ATTEMPTS = 3


def start_local_ray(
    num_cpus: int, *, attempts: int = START_ATTEMPTS, log: Callable[[str], None] = print, **kwargs: Any
) -> None:
    """``ray.init`` of a new local instance with ``num_cpus`` CPUs, no dashboard and Ray's logging
    left alone (``kwargs`` go to ``ray.init``). Ray 2.61 gives a new node a fixed 30 s to register;
    on a machine busy with other runs (several starting at once) that can pass, and ``ray.init``
    raises "The current node timed out during startup": start again, up to ``attempts`` times.
    Any other error is raised at once."""
    import ray

    options = {"include_dashboard": False, "configure_logging": False, **kwargs}
    for attempt in range(1, attempts + 1):
        try:
            ray.init(address="local", num_cpus=num_cpus, **options)
            return
        except Exception as e:  # noqa: BLE001 - Ray raises a bare Exception for this
            if "timed out during startup" not in str(e) or attempt == attempts:
                raise
            log(f"Ray did not start ({e}); attempt {attempt + 1} of {attempts}")
            ray.shutdown()
            time.sleep(5.0 * attempt)
