"""The module paths of release 0.1.0's flat layout, kept importable for one release: importing one
warns (``DeprecationWarning``) and gives the module at its new path, so user code and pickles that
name an old path (checkpoints pickle classes by module) still load."""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
import warnings

MOVED = {  # old path -> new path
    "rllib_damarl.delay_models": "rllib_damarl.delays.models",
    "rllib_damarl.delays": None,  # now a package (rllib_damarl.delays.config holds the old module's names)
    "rllib_damarl.spaces": "rllib_damarl.delays.spaces",
    "rllib_damarl.delayed_env": "rllib_damarl.delays.world",
    "rllib_damarl.single_agent": "rllib_damarl.delays.single_agent",
    "rllib_damarl.pending_actions": "rllib_damarl.delays.pending_actions",
    "rllib_damarl.delayed_env_config": "rllib_damarl.integration.env_config",
    "rllib_damarl.env_factory": "rllib_damarl.integration.env_factory",
    "rllib_damarl.with_delays": "rllib_damarl.integration.with_delays",
    "rllib_damarl.callbacks": "rllib_damarl.integration.callbacks",
    "rllib_damarl.policy_loading": "rllib_damarl.integration.policy_loading",
    "rllib_damarl.env_state": "rllib_damarl.integration.env_state",
    "rllib_damarl.local_ray": "rllib_damarl.integration.local_ray",
    "rllib_damarl.registration": "rllib_damarl.tune.registration",
    "rllib_damarl.experiment_file": "rllib_damarl.tune.experiment_file",
    "rllib_damarl.tune_callbacks": "rllib_damarl.tune.callbacks",
    "rllib_damarl.stop_conditions": "rllib_damarl.tune.stop_conditions",
    "rllib_damarl.result_rows": "rllib_damarl.tune.result_rows",
    "rllib_damarl.evaluation": "rllib_damarl.analysis.evaluation",
    "rllib_damarl.robustness": "rllib_damarl.analysis.robustness",
    "rllib_damarl.plotting": "rllib_damarl.analysis.plotting",
    "rllib_damarl.stats": "rllib_damarl.analysis.stats",
}
MOVED = {old: new for old, new in MOVED.items() if new is not None}


class _Alias(importlib.abc.Loader):
    def __init__(self, new: str):
        self.new = new

    def create_module(self, spec):
        return importlib.import_module(self.new)

    def exec_module(self, module) -> None:
        pass


class MovedModules(importlib.abc.MetaPathFinder):
    """Finds an old module path: the module at its new path, with a DeprecationWarning."""

    def find_spec(self, fullname, path=None, target=None):
        new = MOVED.get(fullname)
        if new is None:
            return None
        warnings.warn(
            f"{fullname} moved to {new}; the old path goes in the next release", DeprecationWarning, stacklevel=2
        )
        return importlib.util.spec_from_loader(fullname, _Alias(new))


# Old modules named like a public name of the package (``rllib_damarl.with_delays``, the function):
# the import system binds a module it loads to its parent's attribute, which would replace the function,
# so these are aliased at once, without a warning.
EAGER = ("rllib_damarl.with_delays",)


def install() -> None:
    """Adds the finder once (idempotent), and the eager aliases."""
    for old in EAGER:
        sys.modules.setdefault(old, importlib.import_module(MOVED[old]))
    if not any(isinstance(f, MovedModules) for f in sys.meta_path):
        sys.meta_path.append(MovedModules())
