"""The Discrete(9) action shared by the ego and every MV.

``action = 3 * lateral + longitudinal``:

| index | lateral (v_y)      | longitudinal (a_x) |
|-------|--------------------|--------------------|
| 0     | right, -v_y_max    | brake, -a_x_max    |
| 1     | right              | hold, 0            |
| 2     | right              | accelerate, +a_x   |
| 3     | keep lane, 0       | brake              |
| 4     | keep lane          | hold               |
| 5     | keep lane          | accelerate         |
| 6     | left, +v_y_max     | brake              |
| 7     | left               | hold               |
| 8     | left               | accelerate         |

The magnitudes come from the scenario (the paper: 1.8 m/s and 2 m/s^2). ``v_y > 0`` is
to the left; ``v_y = 0`` keeps the lane the vehicle is in (it steers back to its centre).
"""

from __future__ import annotations

N_ACTIONS = 9
RIGHT, KEEP, LEFT = 0, 1, 2  # lateral part
BRAKE, HOLD, ACCELERATE = 0, 1, 2  # longitudinal part
KEEP_LANE = 3 * KEEP + HOLD  # action 4: keep the lane at constant speed


def action_index(lateral: int, longitudinal: int) -> int:
    return 3 * lateral + longitudinal


def split(action: int) -> tuple[int, int]:
    """(lateral, longitudinal) parts of an action index."""
    return divmod(int(action), 3)


def command(action: int, lateral_speed: float, acceleration: float) -> tuple[float, float]:
    """(v_y [m/s], a_x [m/s^2]) for an action index, given the two magnitudes."""
    lateral, longitudinal = split(action)
    return (lateral - 1) * lateral_speed, (longitudinal - 1) * acceleration
