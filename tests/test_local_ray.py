"""The embedded Ray: always a new local instance, started again when Ray's node start times out."""

import time

import pytest

from rllib_damarl.integration import local_ray


@pytest.fixture
def fake_ray(monkeypatch):
    import ray

    calls, logs = [], []
    monkeypatch.setattr(ray, "shutdown", lambda: None)
    monkeypatch.setattr(time, "sleep", lambda s: None)
    return ray, calls, logs


def test_a_new_local_instance_never_a_running_cluster(fake_ray, monkeypatch):
    ray, calls, logs = fake_ray
    monkeypatch.setattr(ray, "init", lambda **kw: calls.append(kw))
    local_ray.start_local_ray(2, log_to_driver=False)
    assert calls == [
        {
            "address": "local",
            "num_cpus": 2,
            "include_dashboard": False,
            "configure_logging": False,
            "log_to_driver": False,
        }
    ]


def test_ray_starts_again_when_its_node_times_out_and_fails_at_once_on_other_errors(fake_ray, monkeypatch):
    ray, calls, logs = fake_ray

    def init(**kwargs):
        calls.append(kwargs)
        if len(calls) < 3:
            raise Exception("The current node timed out during startup. This could happen because ...")

    monkeypatch.setattr(ray, "init", init)
    local_ray.start_local_ray(1, attempts=3, log=logs.append)
    assert len(calls) == 3 and len(logs) == 2 and "attempt 2 of 3" in logs[0]
    calls.clear()
    with pytest.raises(Exception, match="timed out during startup"):  # attempts used up
        local_ray.start_local_ray(1, attempts=2, log=logs.append)
    assert len(calls) == 2

    def broken(**kwargs):
        calls.append(kwargs)
        raise ValueError("When connecting to an existing cluster, num_cpus and num_gpus must not be provided.")

    calls.clear()
    monkeypatch.setattr(ray, "init", broken)
    with pytest.raises(ValueError, match="existing cluster"):
        local_ray.start_local_ray(1, attempts=3, log=logs.append)
    assert len(calls) == 1
