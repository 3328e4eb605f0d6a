"""Public, stable API of the regret lane-change model (SPEC §1).

``RegretParams()`` is the paper's Table I driver; ``net_advantage`` returns ``e_ck``;
``decide`` is True where the driver changes lanes. The implementation lives in
:mod:`mixed_traffic.drivers.regret`.
"""

from mixed_traffic.drivers.regret import (
    RegretParams,
    decide,
    net_advantage,
    probability_weight,
    regret_effect,
    success_probability,
)

__all__ = ["RegretParams", "decide", "net_advantage", "probability_weight", "regret_effect", "success_probability"]
