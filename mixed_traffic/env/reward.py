"""The ego's reward as named parts (the paper, Sec. IV-A): r = w_s r_s + w_v r_v + w_c r_c + w_h r_h.

The parts are copied into ``info["reward_parts"]`` so that scoring reads the same names.
"""

from __future__ import annotations

import math

from mixed_traffic.scenarios import RewardConfig


def speed_reward(v_x: float, cfg: RewardConfig) -> float:
    """r_v: 1 at the target speed, falling linearly to 0 at v_min and v_max."""
    if cfg.v_min < v_x <= cfg.v_target:
        return (v_x - cfg.v_min) / (cfg.v_target - cfg.v_min)
    if cfg.v_target < v_x <= cfg.v_max:
        return (cfg.v_max - v_x) / (cfg.v_max - cfg.v_target)
    return 0.0


def reward_parts(
    crashed: bool, v_x: float, lane_offset: float, front_gap: float, front_rel_speed: float, cfg: RewardConfig
) -> dict[str, float]:
    """Unweighted parts. ``front_gap`` is inf with nobody ahead in the ego's lane."""
    headway = front_gap / abs(front_rel_speed) if front_rel_speed != 0.0 else math.inf
    return {
        "collision": -1.0 if crashed else 0.0,
        "speed": speed_reward(v_x, cfg),
        "centring": -1.0 if abs(lane_offset) >= cfg.d_c else 0.0,
        "headway": -1.0 if headway < cfg.t_min or front_gap < cfg.d_s else 0.0,
    }


def total_reward(parts: dict[str, float], cfg: RewardConfig) -> float:
    return (
        cfg.w_s * parts["collision"]
        + cfg.w_v * parts["speed"]
        + cfg.w_c * parts["centring"]
        + cfg.w_h * parts["headway"]
    )
