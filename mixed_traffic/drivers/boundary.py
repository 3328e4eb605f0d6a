"""The regret model's decision boundary: the gap above which a driver changes lanes.

For a blocked driver (``v_s < v_b``, so ``q(du_nc) > 0``) the net advantage ``e_ck``
grows with the weighted success probability ``w(p_hat)``, which grows with the gap
``d``. ``e_ck = 0`` where ``w(p_hat) = Q / (q(du_nc) + Q)`` with ``Q = -q(-1)``, the
regret of a collision; inverting ``w`` and ``p_hat`` gives the boundary in closed form::

    p*  = exp(-(ln((q(du_nc) + Q) / Q) / beta1) ** (1 / beta2))
    d*  = (v_f - v_c) * tau_s * p*

The driver changes lanes (C) for ``d > d*`` and keeps (K) below.
"""

from __future__ import annotations

import numpy as np

from mixed_traffic.drivers.regret import MIN_SPEED, RegretParams, regret_effect


def decision_boundary(params: RegretParams, v_s, v_c, v_f, v_b):
    """d* [m]: the gap above which the driver changes lanes; arrays broadcast.

    0 where the driver changes at any gap (nobody gaining on it: ``v_f <= v_c``), inf
    where it never changes (not blocked: ``v_b <= v_s``).
    """
    v_s, v_c, v_f, v_b = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (v_s, v_c, v_f, v_b)))
    v_s_c, v_f_c = np.maximum(v_s, MIN_SPEED), np.maximum(v_f, MIN_SPEED)
    q = regret_effect(params.eta1 * (v_b / (v_s_c * v_f_c**2) - 1.0 / v_f_c**2), params)
    collision = -float(regret_effect(-1.0, params))  # Q >= 0
    closing = v_f - v_c  # [m/s]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        w_star = collision / (q + collision)  # the weight at which e_ck = 0
        if params.beta2 > 0.0:
            p_star = np.exp(-((-np.log(w_star) / params.beta1) ** (1.0 / params.beta2)))
        else:  # w = exp(-beta1) for every p in (0, 1): change at any gap or only beyond the horizon
            p_star = np.where(np.exp(-params.beta1) > w_star, 0.0, 1.0)
        d_star = closing * params.tau_s * np.nan_to_num(p_star, nan=0.0)
    d_star = np.where(closing > 0.0, d_star, 0.0)
    d_star = np.where(q > 0.0, d_star, np.inf)
    return float(d_star) if d_star.ndim == 0 else d_star
