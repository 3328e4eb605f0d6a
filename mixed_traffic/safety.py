"""The safety supervisor (the paper, Sec. IV-B): it vetoes ego actions that the regret
model predicts to end too close to a human driver.

At each decision, for a :class:`~mixed_traffic.env.snapshot.TrafficSnapshot`:

1. **Predict each MV's decision** (``prediction``, :data:`PREDICTIONS`). ``"regret"`` (the
   paper's): an MV already moving sideways goes on doing so; a blocked MV whose ``e_ck``
   is positive on a side starts a lane change there; any other MV keeps its lane.
   The ablations: ``"none"``, only an MV already moving sideways goes on doing so (nobody
   is predicted to start a change); ``"constant"``, every MV keeps the lateral speed it
   has now (a constant-velocity projection: nobody starts a change, and a change under way
   goes on at its measured rate); ``"oracle"``, each MV's own policy asked on its actual
   observation, the lateral part of the action it is about to take (the ego env's
   snapshot carries it: ``TrafficSnapshot.mv_lateral_actions``); ``"worst-case"``, every
   MV may change lanes at any instant, to either side: over the horizon it is taken to be
   anywhere within ``lateral_speed * t`` of where it is now, so at instant ``t`` it occupies
   every lane that band touches (an MV's lateral speed never exceeds a lane change's, so
   this covers whatever it does). MVs keep their current speed.

   The regret model's parameters for ``"regret"`` (``driver_model``, :data:`DRIVER_MODELS`):
   ``"table-i"`` (the default), the paper's Table I driver for every MV; ``"scenario"``, the
   parameters the scenario's MVs share (Table I's where they differ): an oracle of
   parameters, told what the MVs are; or the path of a driver profile file, such as one
   ``mixed-traffic drivers fit`` wrote from observed decisions.
2. **Project** the MVs and the ego, for each of the 9 actions, over ``t_pred`` with Euler
   steps of ``dt``: ``v_x += a_x dt; x += v_x dt; y += v_y dt`` (speeds never below 0).
3. **Label** an action unsafe if at some projected instant the ego and an MV share a lane
   with a longitudinal gap (bumper to bumper) below ``d_s``, or the ego leaves the road
   (past a lane drop's end the edge is the next lane line, and the wall across the ending
   lane is checked like a standing vehicle).
   We read "share a lane" as the paper's own start requires (the paper, Sec. IV-B) and,
   with ``exempt_followers`` (the default), count only the conflicts the ego can avoid: an
   MV ahead of or alongside the ego, or an MV in a lane the ego is moving into. A follower
   in the ego's own lane is not the ego's to avoid (braking for it would only make things
   worse); ``exempt_followers=False`` counts it too, as the paper's rule reads. With
   ``braking_margin`` (the default) the gap to an
   MV ahead must also leave room to brake to its speed, ``d_s + closing^2 / (2 a_x)``:
   the paper's 0.7 s horizon alone cannot stop an ego closing faster than
   ``sqrt(2 a_x d_s)`` (8.5 m/s with the paper's numbers) before it hits the MV.
4. **Replace** an unsafe action: a lane change or an off-road action becomes lane keeping
   (same longitudinal part); an acceleration becomes deceleration; anything else, or a
   replacement that is still unsafe, becomes "keep lane and decelerate", the fallback.
   With ``fallback_deceleration`` above the action's ``acceleration`` the fallback brakes
   that hard (the car's emergency braking, say): it is projected so in step 2, and the
   learner asks the env for it (``ego_brake_deceleration``) when it sends the fallback in
   place of an unsafe action. An action that itself brakes keeps the action's deceleration.

All 9 actions are judged in one vectorised pass, so :meth:`SafetySupervisor.safe_actions`
is as cheap as judging one.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np

from mixed_traffic.common.actions import BRAKE, KEEP, N_ACTIONS, action_index, split
from mixed_traffic.drivers.regret import RegretParams
from mixed_traffic.drivers.regret_driver import is_blocked, side_advantages
from mixed_traffic.env.neighbours import lane_end_obstacles
from mixed_traffic.env.snapshot import TrafficSnapshot
from mixed_traffic.scenarios import Scenario
from mixed_traffic.scenarios.model import DRIVER_MODELS

CHANGING_SPEED = 0.3  # [m/s] an MV moving sideways faster than this is changing lanes
PREDICTIONS = ("regret", "none", "constant", "oracle", "worst-case")  # how the MVs' lateral moves are predicted
SAFE_FALLBACK = action_index(KEEP, BRAKE)  # keep lane and decelerate
_LATERAL_PART = np.array([split(a)[0] for a in range(N_ACTIONS)])  # 0 right, 1 keep, 2 left, per action
_LONGITUDINAL_PART = np.array([split(a)[1] for a in range(N_ACTIONS)])  # 0 brake, 1 hold, 2 accelerate
_KEEP_LANE = np.array([action_index(KEEP, split(a)[1]) for a in range(N_ACTIONS)])  # the same, keeping the lane
_ACTIONS = np.arange(N_ACTIONS)
# (9,) off-road masks per action, for each (right, keep, left) off-road combination
_OFF_ROAD = {
    (right, keep, left): np.array((right, keep, left))[_LATERAL_PART]
    for right in (False, True)
    for keep in (False, True)
    for left in (False, True)
}
for _mask in _OFF_ROAD.values():
    _mask.flags.writeable = False


@dataclass(frozen=True)
class Verdict:
    """What the supervisor made of one ego action."""

    action: int  # the action asked for
    unsafe: bool
    replacement: int  # the action to send to the env (== action when safe)
    reason: str | None  # "off-road", "mv-lane-change", "ego-lane-change", "following" or None
    mv: str | None  # the MV in conflict, if any
    still_unsafe: bool = False  # even the replacement was judged unsafe
    hard_brake: bool = False  # the replacement is the fallback at the supervisor's fallback_deceleration


@dataclass(frozen=True)
class Judgement:
    """The supervisor's view of all 9 actions in one state."""

    unsafe: np.ndarray  # (9,) bool
    off_road: np.ndarray  # (9,) bool
    conflict: np.ndarray  # (9, m, K) bool: action, nearby MV, projected instant
    near: np.ndarray  # (m,) indices (among the MVs) of the MVs checked; from n_mv on, lane-end walls
    mv_lateral_speed: np.ndarray  # (n_mv,) [m/s] predicted lateral speeds (0 for MVs not checked)
    names: tuple[str, ...]  # the ego's, the MVs', then the checked walls' ("end of lane 0")
    fallback_unsafe: bool | None = None  # the fallback at fallback_deceleration; None: as unsafe[SAFE_FALLBACK]

    @property
    def fallback_is_unsafe(self) -> bool:
        """Whether the fallback the supervisor sends (at its own deceleration) is judged unsafe."""
        return bool(self.unsafe[SAFE_FALLBACK] if self.fallback_unsafe is None else self.fallback_unsafe)

    def why(self, action: int) -> tuple[str | None, str | None]:
        """(reason, MV name) for an action: reason is "off-road", "mv-lane-change",
        "ego-lane-change", "following", or None when the action is safe."""
        if self.off_road[action]:
            return "off-road", None
        if not self.unsafe[action]:
            return None, None
        m = int(self.near[np.argmax(self.conflict[action].any(axis=1))])
        if m < len(self.mv_lateral_speed) and self.mv_lateral_speed[m] != 0.0:
            return "mv-lane-change", self.names[m + 1]
        return ("ego-lane-change" if _LATERAL_PART[action] != 1 else "following"), self.names[m + 1]


class SafetySupervisor:
    """Vetoes and replaces unsafe ego actions; see the module docstring.

    ``params`` are the regret parameters it assumes for every MV (the paper: all
    drivers are the same, Table I) and ``driver_model`` the name of where they came from
    (recorded in :meth:`settings`; :meth:`from_scenario` resolves it); ``t_pred`` [s],
    ``d_s`` [m] and ``dt`` [s] the prediction; ``lateral_speed`` [m/s] and
    ``acceleration`` [m/s^2] the actions'; ``fallback_deceleration`` [m/s^2] the fallback's
    braking (None: ``acceleration``, the action's). ``prediction`` is one of
    :data:`PREDICTIONS`; ``braking_margin`` and ``exempt_followers`` are this supervisor's
    departures from the paper (both on by default; off, the paper's rule).
    """

    def __init__(
        self,
        t_pred: float = 0.7,
        d_s: float = 18.0,
        dt: float = 0.1,
        lateral_speed: float = 1.8,
        acceleration: float = 2.0,
        params: RegretParams = RegretParams(),
        mv_sensing_range: float = 60.0,
        braking_margin: bool = True,
        prediction: str = "regret",
        exempt_followers: bool = True,
        driver_model: str = "table-i",
        fallback_deceleration: float | None = None,
    ):
        if not (t_pred > 0 and dt > 0 and d_s >= 0):
            raise ValueError(f"need t_pred > 0, dt > 0 and d_s >= 0; got t_pred={t_pred}, dt={dt}, d_s={d_s}")
        if prediction not in PREDICTIONS:
            raise ValueError(f"prediction must be one of {', '.join(PREDICTIONS)}; got {prediction!r}")
        fallback = acceleration if fallback_deceleration is None else fallback_deceleration
        if isinstance(fallback, bool) or not isinstance(fallback, (int, float)) or not fallback >= acceleration:
            raise ValueError(
                f"fallback_deceleration must be a number of m/s^2 at least the action's {acceleration}; "
                f"got {fallback_deceleration!r}"
            )
        self.prediction, self.exempt_followers = prediction, bool(exempt_followers)
        self.t_pred, self.d_s, self.dt = t_pred, d_s, dt
        self.lateral_speed, self.acceleration = lateral_speed, acceleration
        self.fallback_deceleration = float(fallback)
        self.params, self.driver_model = params, str(driver_model)
        self.mv_sensing_range = mv_sensing_range
        self.braking_margin = braking_margin
        steps = max(1, int(round(t_pred / dt)))
        self._k = np.arange(1, steps + 1, dtype=float)  # (K,) projected instants
        self._kdt = self._k * dt  # [s]
        self._horizon = steps * dt  # [s]
        parts = np.array([-1.0, 0.0, 1.0])[:, None]  # right / brake, keep / hold, left / accelerate
        self._dv = parts * acceleration * self._kdt  # (3, K) [m/s] speed change per longitudinal part (v_x += a_x dt)
        self._hard_fallback = self.fallback_deceleration > acceleration
        if self._hard_fallback:  # a fourth longitudinal part: the fallback's braking
            self._dv = np.concatenate((self._dv, -self.fallback_deceleration * self._kdt[None]))  # (4, K)
        self._decelerations = np.array([acceleration] * 3 + [self.fallback_deceleration] * self._hard_fallback)
        self._spread = lateral_speed * self._kdt if prediction == "worst-case" else None  # (K,) [m]
        self._dy = parts * lateral_speed * self._kdt  # (3, K) [m] lateral shift per lateral part
        self._dy_first_last = self._dy[:, 0].tolist(), self._dy[:, -1].tolist()
        self._no_conflict = np.zeros((N_ACTIONS, 0, steps), dtype=bool)  # no MV near: (9, 0, K)
        self._no_conflict.flags.writeable = False

    @classmethod
    def from_scenario(cls, scenario: Scenario, **overrides) -> SafetySupervisor:
        """The scenario's horizon, threshold, prediction, driver model and action sizes;
        ``overrides`` replace any of them. ``driver_model`` (:func:`resolve_driver_model`)
        gives the regret parameters assumed for every MV, unless ``params`` is given."""
        settings = dict(
            t_pred=scenario.safety.t_pred,
            d_s=scenario.safety.d_s,
            dt=scenario.dt,
            lateral_speed=scenario.lateral_speed,
            acceleration=scenario.acceleration,
            mv_sensing_range=scenario.mv_sensing_range,
            prediction=scenario.safety.prediction,
            driver_model=scenario.safety.driver_model,
        )
        settings.update(overrides)
        if "params" not in overrides:
            settings["params"] = resolve_driver_model(settings["driver_model"], scenario)
        return cls(**settings)

    def settings(self) -> dict:
        """What decides this supervisor's verdicts, as plain values (a run records them)."""
        return {
            "driver_model": self.driver_model,
            "params": dataclasses.asdict(self.params),
            "fallback_deceleration": self.fallback_deceleration,
            "t_pred": self.t_pred,
            "d_s": self.d_s,
            "dt": self.dt,
            "prediction": self.prediction,
            "braking_margin": self.braking_margin,
            "exempt_followers": self.exempt_followers,
            "mv_sensing_range": self.mv_sensing_range,
        }

    # --- prediction --------------------------------------------------------------------

    def predict_mv_lateral_speeds(self, snapshot: TrafficSnapshot, mvs=None) -> np.ndarray:
        """[m/s] the lateral speed over the horizon of each MV in ``mvs`` (indices among
        the MVs; all by default), by this supervisor's ``prediction``."""
        mvs = range(len(snapshot.x) - 1) if mvs is None else np.asarray(mvs).tolist()
        predicted = np.zeros(len(mvs))
        lateral_speeds = snapshot.lateral_speed.tolist()
        if self.prediction == "worst-case":  # not a speed: judge() spreads each MV over the lanes it can reach
            return predicted
        if self.prediction == "constant":
            for n, m in enumerate(mvs):
                predicted[n] = lateral_speeds[m + 1]
            return predicted
        if self.prediction == "oracle":
            intended = snapshot.mv_lateral_actions
            if intended is None:
                raise ValueError(
                    "prediction 'oracle' needs a snapshot that carries the MVs' lateral actions "
                    "(mv_lateral_actions): take it from the ego env's snapshot()"
                )
            steps = intended.tolist()
            for n, m in enumerate(mvs):
                predicted[n] = (steps[m] - KEEP) * self.lateral_speed  # RIGHT = KEEP - 1, LEFT = KEEP + 1
            return predicted
        for n, m in enumerate(mvs):
            current = lateral_speeds[m + 1]
            if abs(current) > CHANGING_SPEED:
                predicted[n] = math.copysign(self.lateral_speed, current)
                continue
            if self.prediction == "none":
                continue
            obs = snapshot.mv_observations[m].tolist()  # the float32 values as floats: the same tests, cheaper
            if not is_blocked(obs, self.mv_sensing_range):
                continue
            advantages = side_advantages(obs, self.params, self.mv_sensing_range)
            side = max(advantages, key=advantages.get, default=None)
            if side is not None and advantages[side] > 0.0:
                predicted[n] = self.lateral_speed if side == "left" else -self.lateral_speed
        return predicted

    def judge(self, snapshot: TrafficSnapshot) -> Judgement:
        """Judge all 9 ego actions in ``snapshot``.

        An action is a lateral part and a longitudinal part: the ego's lanes over the
        horizon depend on the first only, its positions and speeds on the second only, so
        both are projected for the 3 parts each and combined into the 9 actions at the end.
        """
        road, dt, a = snapshot.road, self.dt, self.acceleration
        x, v, y, length, width = snapshot.x, snapshot.speed, snapshot.y, snapshot.length, snapshot.width
        # Plain floats up to the MVs within reach: most decisions have none, and then
        # nothing else is computed (a loop over a few MVs costs less than numpy's calls).
        xs, vs, lengths = x.tolist(), v.tolist(), length.tolist()
        x0, v0, y0, half = xs[0], vs[0], float(y[0]), float(width[0]) / 2
        # Off-road per lateral part: the ego moves sideways monotonically, so its extreme
        # positions over the horizon are at the first or the last instant (right, keep, left).
        front = x0 + lengths[0] / 2
        low, high = road_edges(road, front)
        # the ego's front may pass a lane's end within the horizon: then the edges per instant
        crossing = bool(road.lane_ends) and any(
            front < end.x <= front + (v0 + a * self._horizon) * self._horizon for end in road.lane_ends
        )
        first, last = self._dy_first_last
        off = (
            bool(y0 + last[0] - half < low or y0 + first[0] + half > high),
            bool(y0 - half < low or y0 + half > high),
            bool(y0 + first[2] - half < low or y0 + last[2] + half > high),
        )
        off_road = _OFF_ROAD[off]
        # Only MVs that could come within d_s over the horizon matter: those closer than
        # d_s plus what the gap can close by (and, with the braking margin, the room to brake).
        extent, horizon = self.d_s + max(lengths), self._horizon
        speed_change, braking, two_a = self.fallback_deceleration * horizon, self.braking_margin, 2 * a

        def within_reach(other_x: float, other_speed: float) -> bool:
            closing = abs(other_speed - v0) + speed_change  # [m/s] at most
            reach = extent + closing * horizon
            if braking:
                reach += closing * closing / two_a
            return abs(other_x - x0) < reach

        near = [m for m in range(len(xs) - 1) if within_reach(xs[m + 1], vs[m + 1])]
        # A lane drop within reach: the wall across the ending lane stands there like a
        # stopped vehicle, and beyond it the road's edge is the next lane line.
        walls = [wall for wall in _walls(road) if within_reach(wall[0], 0.0)] if road.lane_ends else []
        names = snapshot.names
        if not near and not walls and not crossing:
            return Judgement(off_road.copy(), off_road, self._no_conflict, _NO_MVS, _zeros(len(xs) - 1), names)
        near = np.array(near, dtype=np.intp)
        mv_vy = np.zeros(len(xs) - 1)
        # The ego per longitudinal part (brake, hold, accelerate, and with a harder fallback
        # its braking: L = 3 or 4) and per lateral part (right, keep, left): (L, K) and
        # (3, K). Speeds never drop below 0.
        ego_v = np.maximum(v0 + self._dv, 0.0)
        ego_x = x0 + np.add.accumulate(ego_v, axis=1) * dt
        ego_y = y0 + self._dy
        near_vy = mv_vy[near] = self.predict_mv_lateral_speeds(snapshot, near)
        # The others at constant speed: (m, K).
        i = near + 1
        other_x, other_v, other_y, other_length, other_width = x[i], np.maximum(v[i], 0.0), y[i], length[i], width[i]
        fallback_off_road = off[1]
        if crossing:  # per action: (3 lateral, 1, K) against the edges per longitudinal part (L, K)
            low, high = road_edges(road, ego_x + float(length[0]) / 2)
            off_grid = ((ego_y[:, None] - half < low) | (ego_y[:, None] + half > high)).any(axis=2)  # (3, L)
            off_road, fallback_off_road = off_grid[:, :3].reshape(N_ACTIONS), bool(off_grid[1, -1])
        if walls:  # after the MVs, as standing vehicles: speed and lateral speed 0
            columns = np.array([(*wall[:4], 0.0, 0.0) for wall in walls]).T
            ours = (other_x, other_y, other_length, other_width, other_v, near_vy)
            other_x, other_y, other_length, other_width, other_v, near_vy = (
                np.concatenate(pair) for pair in zip(ours, columns, strict=True)
            )
            near = np.concatenate((near, len(xs) - 1 + np.arange(len(walls))))
            names = names + tuple(wall[4] for wall in walls)
        mv_v = other_v[:, None]
        mv_x = other_x[:, None] + mv_v * self._kdt
        mv_y = other_y[:, None] + near_vy[:, None] * self._kdt
        # Lanes occupied, as ranges [lo, hi) of lane indices; sharing one = ranges overlap.
        # The ego's 3 lateral parts and the m MVs in one (3 + m, K) array, then per lateral
        # part: (3, m, K).
        lane_width = road.lane_width
        ys = np.concatenate((ego_y, mv_y))
        halves = np.concatenate(((half, half, half), other_width / 2))[:, None]
        if self._spread is not None:  # worst-case: each MV (not a wall) anywhere within lateral_speed * t
            is_mv = np.arange(len(near)) < len(near) - len(walls)
            halves = halves + np.concatenate(((False,) * 3, is_mv))[:, None] * self._spread
        lo, hi = np.floor((ys - halves) / lane_width), np.ceil((ys + halves) / lane_width)
        top, bottom = np.minimum(hi[:3, None], hi[3:]), np.maximum(lo[:3, None], lo[3:])
        overlap = top > bottom
        # The ego enters a lane it is not in now, and the MV is in that lane.
        now_lo, now_hi = math.floor((y0 - half) / lane_width), math.ceil((y0 + half) / lane_width)
        entering = overlap & ((top > now_hi) | (bottom < now_lo))
        # Per longitudinal part: (L, m, K).
        dx = mv_x - ego_x[:, None]
        gap = np.abs(dx) - ((length[0] + other_length) / 2)[:, None]
        ahead = dx > 0.0
        ahead_or_alongside = ahead | (gap < 0.0)
        if self.braking_margin:  # the ego must still be able to brake to the speed of an MV ahead
            closing = np.maximum(ego_v[:, None] - mv_v, 0.0)
            room = closing * closing / (2 * self._decelerations[:, None, None])
            too_close = gap < self.d_s + np.where(ahead, room, 0.0)
        else:
            too_close = gap < self.d_s
        # Action = 3 * lateral part + longitudinal part (mixed_traffic.common.actions): (3, L, m, K) -> (9, m, K),
        # and the harder fallback (keep lane, L's fourth part) apart.
        sharing = overlap[:, None] & ahead_or_alongside if self.exempt_followers else overlap[:, None]
        grid = (sharing | entering[:, None]) & too_close
        conflict = grid[:, :3].reshape(N_ACTIONS, len(near), len(self._k))
        unsafe = off_road | conflict.any(axis=(1, 2))
        fallback = bool(fallback_off_road or grid[KEEP, 3].any()) if self._hard_fallback else None
        return Judgement(unsafe, off_road, conflict, near, mv_vy, names, fallback)

    # --- decisions ---------------------------------------------------------------------

    def safe_actions(self, snapshot: TrafficSnapshot) -> np.ndarray:
        """(9,) bool, True where the action is judged safe."""
        return ~self.judge(snapshot).unsafe

    def check(self, action: int, snapshot: TrafficSnapshot, judgement: Judgement | None = None) -> Verdict:
        """Judge ``action`` and give its replacement by the rules of the paper, Sec. IV-B."""
        if not 0 <= int(action) < N_ACTIONS:
            raise ValueError(f"action must be an int in 0..{N_ACTIONS - 1}, got {action!r}")
        j = self.judge(snapshot) if judgement is None else judgement
        action = int(action)
        if not j.unsafe[action]:
            return Verdict(action, False, action, None, None)
        candidate = int(replacements(j)[action])
        reason, mv = j.why(action)
        fallback = candidate == SAFE_FALLBACK
        still_unsafe = j.fallback_is_unsafe if fallback else bool(j.unsafe[candidate])
        return Verdict(action, True, candidate, reason, mv, still_unsafe, fallback and self._hard_fallback)

    def reachable(self, snapshot: TrafficSnapshot, judgement: Judgement | None = None) -> np.ndarray:
        """(9,) bool: the actions that can reach the env in ``snapshot``, i.e. what the 9
        proposals become (a safe one itself, an unsafe one its replacement)."""
        j = self.judge(snapshot) if judgement is None else judgement
        return _rules(j.unsafe, j.off_road)[1].copy()


def resolve_driver_model(driver_model: str, scenario: Scenario) -> RegretParams:
    """The regret parameters a supervisor assumes for every MV, by ``driver_model``:
    ``"table-i"`` the paper's Table I driver, ``"scenario"`` :func:`shared_driver` (an oracle
    of parameters), otherwise the path of a driver profile file (one ``drivers fit`` wrote).
    A bad name or file raises ``ValueError`` with one line that says what is allowed."""
    if driver_model == "table-i":
        return RegretParams()
    if driver_model == "scenario":
        return shared_driver(scenario)
    from mixed_traffic.scenarios.profile import ProfileError, load_profile, looks_like_path

    allowed = f"{', '.join(DRIVER_MODELS)} or the path of a driver profile .toml file"
    if not isinstance(driver_model, str) or not looks_like_path(driver_model):
        raise ValueError(f"driver_model must be {allowed}; got {driver_model!r}")
    try:
        return load_profile(driver_model).params
    except ProfileError as error:
        raise ValueError(f"driver_model: {error}") from None


def shared_driver(scenario: Scenario) -> RegretParams:
    """The regret parameters every MV of ``scenario`` (and of its inflow) has, if they agree;
    else the paper's Table I driver (the paper: every driver the same)."""
    drivers = {mv.driver for mv in scenario.mvs} | {stream.driver for stream in scenario.inflow}
    if len(drivers) == 1 and isinstance(next(iter(drivers)), RegretParams):
        return next(iter(drivers))
    return RegretParams()


def road_edges(road, front):
    """(low, high) [m]: the y of the road's edges where the ego's front is at ``front`` [m]
    (a float, or an array for one edge each): past a lane's end, the next lane line."""
    low, high = -road.shoulder, road.width + road.shoulder
    for end in road.lane_ends:
        if end.lane == 0:
            low = np.where(front >= end.x, road.lane_width, low)
        else:
            high = np.where(front >= end.x, road.width - road.lane_width, high)
    return low, high


_NO_MVS = np.zeros(0, dtype=np.intp)
_NO_MVS.flags.writeable = False


@functools.lru_cache(maxsize=256)
def _zeros(n: int) -> np.ndarray:
    """A read-only (n,) array of zeros (the predicted lateral speeds when no MV is near)."""
    zeros = np.zeros(n)
    zeros.flags.writeable = False
    return zeros


@functools.lru_cache(maxsize=64)
def _walls(road) -> tuple[tuple[float, float, float, float, str], ...]:
    """The walls across ending lanes, as standing vehicles: x, y, length, width, name."""
    return tuple(
        (*map(float, row), f"end of lane {end.lane}")
        for row, end in zip(lane_end_obstacles(road), road.lane_ends, strict=True)
    )


def replacements(j: Judgement) -> np.ndarray:
    """(9,) int: what each action becomes if unsafe: a lane change or an off-road
    action keeps the lane, anything else (an acceleration included) keeps the lane and
    brakes, and so does a replacement that is still unsafe."""
    return _rules(j.unsafe, j.off_road)[0]


_RULES: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}  # (unsafe, off_road) masks -> (replacements, reachable)


def _rules(unsafe: np.ndarray, off_road: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The replacements and the reachable mask for one (unsafe, off-road) pair of masks,
    worked out once per pair (there are at most 2^9 * 2^3) and kept read-only."""
    key = unsafe.tobytes() + off_road.tobytes()
    rules = _RULES.get(key)
    if rules is None:
        candidate = np.where(off_road | (_LATERAL_PART != KEEP), _KEEP_LANE, SAFE_FALLBACK)
        replacement = np.where(unsafe[candidate], SAFE_FALLBACK, candidate)
        reachable = np.zeros(N_ACTIONS, dtype=bool)
        reachable[np.where(unsafe, replacement, _ACTIONS)] = True
        replacement.flags.writeable = reachable.flags.writeable = False
        rules = _RULES[key] = (replacement, reachable)
    return rules
