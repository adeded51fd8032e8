"""Trust models by config name: the seven of SPEC section 6 and any plugin.

Every model, built-in or not, is an entry point of group ``mhmr.trust_models``
(``mhmr_common.plugins``); ours are declared in ``trust_server``'s setup.py.
``MODELS`` maps names to classes and imports a model only when it is asked
for, so a broken plugin installed alongside never stops a run of another one.
"""
from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import Any

from mhmr_common import plugins
from mhmr_common.config import ConfigError

from .base import PooledView, TaskInfo, TeamInfo, TrustModel
from .params import check_params


def load_model_class(name: str, field: str = "trust.model") -> type[TrustModel]:
    """The class registered as ``name``, checked to be a usable TrustModel;
    every problem is one line naming the model and who provides it."""
    found, cls = plugins.load(plugins.TRUST_MODELS, name, field)
    if not (isinstance(cls, type) and issubclass(cls, TrustModel)):
        raise ConfigError(f"{found.describe()} is not a TrustModel subclass "
                          f"(got {type(cls).__name__} {getattr(cls, '__qualname__', cls)!r}); "
                          f"subclass trust_server.models.base.TrustModel")
    if getattr(cls, "__abstractmethods__", None):
        missing = ", ".join(sorted(cls.__abstractmethods__))
        raise ConfigError(f"{found.describe()} does not implement {missing}")
    if cls.name != name:
        raise ConfigError(f"{found.describe()}: its class attribute name is {cls.name!r}; set name = {name!r}, "
                          f"the name it is registered under")
    params = getattr(cls, "PARAMS", None)
    if not isinstance(params, dict) or not all(callable(getattr(rule, "ok", None)) and
                                               callable(getattr(rule, "describe", None)) for rule in params.values()):
        raise ConfigError(f"{found.describe()}: PARAMS must be a dict of parameter -> rule "
                          f"(trust_server.models.params.Number)")
    if not isinstance(cls.has_own_gate, bool):
        raise ConfigError(f"{found.describe()}: has_own_gate must be True or False (got {cls.has_own_gate!r})")
    return cls


class _Models(Mapping):
    """name -> model class over the registry; names cost no import, classes load on access."""

    def __getitem__(self, name: str) -> type[TrustModel]:
        if name not in plugins.names(plugins.TRUST_MODELS):
            raise KeyError(name)
        return load_model_class(name)

    def __iter__(self) -> Iterator[str]:
        return iter(plugins.names(plugins.TRUST_MODELS))

    def __len__(self) -> int:
        return len(plugins.names(plugins.TRUST_MODELS))


#: config name -> model class: the built-ins, then plugins, each by name.
MODELS: Mapping[str, type[TrustModel]] = _Models()


def create_model(name: str, params: dict[str, Any] | None, team: TeamInfo) -> TrustModel:
    """Build model ``name`` after checking ``params`` against its declared
    parameters; every problem is a one-line ``ConfigError``."""
    cls = load_model_class(name)
    checked = check_params(name, params, cls.PARAMS)
    if plugins.entry(plugins.TRUST_MODELS, name, "trust.model").builtin:
        return cls(checked, team)   # a failure here is our bug: keep its traceback
    try:
        return cls(checked, team)
    except ConfigError:
        raise
    except Exception as exc:  # noqa: BLE001  a plugin's constructor may raise anything
        found = plugins.entry(plugins.TRUST_MODELS, name, "trust.model")
        raise ConfigError(f"{found.describe()} failed to start: {type(exc).__name__}: {exc}") from None


__all__ = ["MODELS", "create_model", "load_model_class", "TrustModel", "TaskInfo", "TeamInfo", "PooledView"]
