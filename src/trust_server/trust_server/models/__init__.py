"""The seven trust models of SPEC section 6, registered by config name."""
from __future__ import annotations

from typing import Any

from mhmr_common.config import ConfigError

from .ali_et_al import AliEtAl
from .base import PooledView, TaskInfo, TeamInfo, TrustModel
from .ect import ECT
from .guo_et_al import GuoEtAl
from .guo_yang import GuoYang
from .monir import Monir
from .notrust import NoTrust
from .params import check_params
from .xu_dudek import XuDudek

#: config name -> model class, in the paper's order.
MODELS: dict[str, type[TrustModel]] = {
    cls.name: cls for cls in (NoTrust, Monir, XuDudek, GuoYang, AliEtAl, GuoEtAl, ECT)
}


def create_model(name: str, params: dict[str, Any] | None, team: TeamInfo) -> TrustModel:
    """Build model ``name`` after checking ``params`` against its declared
    parameters; every problem is a one-line ``ConfigError``."""
    if name not in MODELS:
        raise ConfigError(f"config: trust.model must be one of {', '.join(MODELS)} (got {name!r})")
    cls = MODELS[name]
    return cls(check_params(name, params, cls.PARAMS), team)


__all__ = ["MODELS", "create_model", "TrustModel", "TaskInfo", "TeamInfo", "PooledView"]
