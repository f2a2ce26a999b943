import os

import pytest
import torch

torch.set_num_threads(1)
os.environ.setdefault("RAY_DEDUP_LOGS", "0")


@pytest.fixture(scope="session")
def ray_session():
    """One local Ray instance (2 CPUs) for every test that needs it; shut down at the end."""
    import ray

    from rllib_damarl.integration.local_ray import start_local_ray

    start_local_ray(2, log_to_driver=False)
    yield ray
    ray.shutdown()
