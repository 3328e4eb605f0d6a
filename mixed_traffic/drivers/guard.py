"""The guard: the low-level safety a traffic simulator's driver model gives a modelled human.

The regret model (the paper, Sec. III) decides *whether* to change lanes, judging the
vehicle approaching from behind through its gap ``d``; the paper leaves the rest of the
driving to the simulator (CARLA's controllers). Without that part a modelled driver
changes in front of a leader it would run into, holds on to a change when someone moves
into the same gap, and brakes no harder than the ego's action (2 m/s^2) when a car cuts
in. The guard adds what traffic simulators do there, each part switchable in a driver
profile's ``[guard]`` table (:class:`GuardParams`):

- ``leader_check``: a change starts only if the driver could follow the target lane's
  leader without braking harder than ``safe_deceleration``: MOBIL's safety criterion
  (Kesting, Treiber & Helbing, "General lane-changing model MOBIL for car-following
  models", Transportation Research Record 1999, 2007), which asks this of the new
  follower, applied to the driver behind its new leader; SUMO's lane-change model checks
  this gap as well (Erdmann, "SUMO's lane-changing model", 2015). The follower stays the
  regret model's (its ``d``).
- ``crossing_check``: the same check on a vehicle further along two lanes over that is
  moving into the same target lane (the vehicle further back yields, so one of two
  drivers heading for one gap goes); it reads the crossing fields of the observation
  (:mod:`mixed_traffic.drivers.observation`).
- ``abort``: a change under way, not yet across the line, is given up when the target
  lane stops passing these checks or somebody is alongside there (SUMO checks the gaps
  during a change too); lane keeping then steers back.
- ``emergency_braking``: when the brake action's deceleration (the scenario's
  ``acceleration``, 2 m/s^2) cannot stop the driver closing on its leader short of
  ``EMERGENCY_MIN_GAP``, it brakes as IDM asks, up to ``emergency_deceleration``.
  IDM's own braking strategy exceeds the comfortable deceleration ``b`` only in such
  critical situations (Treiber, Hennecke & Helbing, Phys. Rev. E 62, 1805, 2000;
  Treiber & Kesting, *Traffic Flow Dynamics*, 2013, Sec. 11.3). Drivers' emergency stops
  on a dry road reach about 6-8 m/s^2, as test-track studies of drivers' collision
  avoidance report (for instance NHTSA's light-vehicle ABS research, DOT HS 809 561,
  2003); the default, 7 m/s^2, is below the vehicle's 8 m/s^2 at full brake.
- ``safe_entry``: a vehicle of the scenario's inflow enters only where it could follow
  the leader at the entry point without braking harder than ``safe_deceleration``
  (:mod:`mixed_traffic.env.inflow`).

Three more parts keep a driver from changing lanes for nothing and from swinging back
and forth between two lanes (docs/drivers.md#lane-change-discipline). The paper's
situation (Sec. III) has nobody ahead in the target lane, so its ``du_nc`` takes the
best speed ``v_b`` as what a change wins; on a road with traffic in both lanes that
makes every lane the driver is not in look free, and a driver that has just changed is
blocked again in its new lane while the one it left looks better:

- ``target_speed``: a change wins the speed the target lane allows: ``v_b`` in
  ``du_nc`` becomes the target lane's leader's speed where that is slower. MOBIL's
  incentive criterion weighs the driver's acceleration in the target lane against its
  present one (Kesting, Treiber & Helbing 2007); SUMO's speed-gain motive compares the
  speeds the two lanes allow (Erdmann, "SUMO's lane-changing model", 2015).
- ``speed_gain``: a change must win at least this much speed [m/s] over the present
  leader; 0 switches it off. It plays the part of MOBIL's switching threshold
  ``Delta a_th``, which makes a change worth only more than a threshold.
- ``dwell_time``: after a change has ended, the driver starts no other for this many
  seconds [s]; 0 switches it off. SUMO's lane-change model builds the wish to change for
  speed up over time and clears it at every change (LC2013's speed-gain motive, reset by
  ``changed()``), so that a change needs a sustained motive and a fresh one must build
  up before the next: a driver settles in its new lane before it judges again.
- ``pull_out_room``: behind a standing leader (a lane's end, a stopped car), while a side
  lane is there and no change is under way, the driver stops this much further back
  than IDM's standstill gap [m]; 0 switches it off. A vehicle here cannot move sideways
  at a standstill: from rest, at the actions' 2 m/s^2 and 1.8 m/s, it covers about 9.4 m
  before it is clear of its lane, so a driver that stopped IDM's 2 m behind the end of
  its lane could never merge. The default, 12 m, is that distance with a margin (at 8 m
  some merges still failed, docs/drivers.md#lane-change-discipline).
- ``ending_lanes``: a driver does not change into a lane that ends anywhere ahead of it
  (a lane drop is signed well before its end), where without it a lane only reads as
  ending within the driver's sensing range; the env builds the observation so
  (:mod:`mixed_traffic.env.observe`). SUMO's strategic motive looks ahead along the
  route in the same way (its ``lcStrategic`` lookahead).

- ``follower_check``: a change starts only where the target lane's follower could stop
  closing on the driver ``EMERGENCY_MIN_GAP`` short of it braking no harder than
  ``safe_deceleration``: ``closing^2 / (2 (d - 1 m)) <= b_safe``. MOBIL's safety
  criterion asks this of the new follower (Kesting, Treiber & Helbing 2007), through the
  follower's IDM; in the kinematic form here it vetoes only the gaps no follower could
  brake for and leaves the regret model its gap acceptance: an aggressive driver's 8 m
  ahead of a car closing at 7 m/s passes (3.5 m/s^2), where IDM's
  form would refuse anything within about 30 m. A driver blocked by a lane's end sees a
  standing leader, whose ``du_nc`` is unbounded (``v_s = 0``), so without this check the
  regret model merges into any gap at all, 1 m ahead of a car alongside included.
- ``cut_ins``: a vehicle ahead in a side lane that is moving over into the driver's lane
  (its lateral speed towards the lane above the observation's crossing threshold,
  0.5 m/s) is the driver's leader from the moment it starts across, where it is nearer
  than the leader in the lane: the driver follows it, and brakes for it in an emergency,
  before its centre is over the line. Without it a driver reacts to a car cutting in
  only once the car's centre is in its lane, about a second after a driver sees it
  coming over, and a car that merged from walking pace 10 m ahead of a driver at 8 m/s
  was hit (docs/drivers.md#lane-change-discipline). SUMO's continuous lane change
  (``--lanechange.duration``) keeps a changing vehicle on both lanes (its "shadow lane")
  while it moves over, so that followers in either lane brake for it (SUMO
  documentation, *Simulation/SublaneModel*); the env builds the observation so
  (:mod:`mixed_traffic.env.observe`).

``enabled = false`` switches the guard off whole: the driver is then the regret model
and IDM alone, as before the guard existed.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from mixed_traffic.drivers.following import IDMParams, idm_acceleration

EMERGENCY_MIN_GAP = 1.0  # [m] emergency braking aims to stop closing this far behind the leader


@dataclass(frozen=True)
class GuardParams:
    """A driver's guard (see the module doc); the defaults are every part on."""

    enabled: bool = True  # false: no guard at all
    leader_check: bool = True  # a change needs a safe gap to the target lane's leader
    crossing_check: bool = True  # ... and to a vehicle ahead moving into that lane from the other side
    abort: bool = True  # a change under way is given up when it becomes unsafe
    emergency_braking: bool = True  # brake harder than the brake action where that cannot avoid a crash
    safe_entry: bool = True  # inflow enters only into a safe gap
    target_speed: bool = True  # a change wins the speed the target lane's leader allows, not v_b
    ending_lanes: bool = True  # nobody changes into a lane that ends ahead, seen or not
    cut_ins: bool = True  # a vehicle ahead moving over into the driver's lane is its leader from the start
    follower_check: bool = True  # a change needs a gap that the target lane's follower could brake for
    safe_deceleration: float = 4.0  # [m/s^2] b_safe: MOBIL's default
    emergency_deceleration: float = 7.0  # [m/s^2] the hardest a driver brakes
    speed_gain: float = 1.0  # [m/s] the least speed a change must win over the present leader; 0: off
    dwell_time: float = 3.0  # [s] no new change starts this soon after one ended; 0: off
    pull_out_room: float = 12.0  # [m] kept behind a standing leader, beyond IDM's gap, to steer out; 0: off

    def __post_init__(self):
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.type == "bool" and not isinstance(value, bool):
                raise ValueError(f"GuardParams.{f.name} must be true or false, got {value!r}")
        if not 0.0 < self.safe_deceleration <= 20.0 or not 0.0 < self.emergency_deceleration <= 20.0:
            raise ValueError(
                "GuardParams.safe_deceleration and emergency_deceleration must be in (0, 20] m/s^2, "
                f"got {self.safe_deceleration!r} and {self.emergency_deceleration!r}"
            )
        for name in GUARD_MAY_BE_ZERO:
            unit, largest, _ = GUARD_LIMITS[name]
            if not 0.0 <= getattr(self, name) <= largest:
                raise ValueError(f"GuardParams.{name} must be in [0, {largest:g}] {unit}, got {getattr(self, name)!r}")

    def wins(self, target_speed: float, leader_speed: float) -> bool:
        """Whether a lane whose traffic allows ``target_speed`` [m/s] is worth leaving a leader at ``leader_speed``."""
        return not self.enabled or target_speed - leader_speed >= self.speed_gain


GUARD_LIMITS = {  # the numbers of [guard]: (unit, largest, meaning); the other keys are true or false
    "safe_deceleration": ("m/s^2", 20.0, "b_safe: the hardest braking a lane change may ask of the driver"),
    "emergency_deceleration": ("m/s^2", 20.0, "the hardest a driver brakes in an emergency"),
    "speed_gain": ("m/s", 20.0, "the least speed a lane change must win over the present leader (0: any gain)"),
    "dwell_time": ("s", 60.0, "after a lane change has ended, no new one starts for this long (0: at once)"),
    "pull_out_room": ("m", 100.0, "room kept behind a standing leader, beyond IDM's standstill gap (0: none)"),
}
# The numbers for which 0 is allowed: it switches the part off.
GUARD_MAY_BE_ZERO = ("speed_gain", "dwell_time", "pull_out_room")
GUARD_OFF = GuardParams(enabled=False)
GUARD_SWITCHES = tuple(f.name for f in dataclasses.fields(GuardParams) if f.name not in GUARD_LIMITS)


def can_follow(speed: float, best_speed: float, gap: float, leader_speed: float, idm: IDMParams, b_safe: float) -> bool:
    """Whether a driver at ``speed`` can follow a leader ``gap`` m ahead braking no harder than ``b_safe``.

    A negative gap (alongside) never can.
    """
    if gap < 0.0:
        return False
    return idm_acceleration(speed, best_speed, gap, leader_speed, idm) >= -b_safe


def can_be_avoided(gap: float, closing: float, b_safe: float) -> bool:
    """Whether a follower ``gap`` m behind, closing at ``closing`` m/s, could stop closing ``EMERGENCY_MIN_GAP``
    short braking no harder than ``b_safe``; a negative gap (alongside) never could."""
    if gap < 0.0:
        return False
    if closing <= 0.0:
        return True
    room = gap - EMERGENCY_MIN_GAP
    return room > 0.0 and closing * closing / (2.0 * room) <= b_safe


def emergency_deceleration(
    speed: float, gap: float, leader_speed: float, wanted: float, comfortable: float, g
) -> float:
    """[m/s^2] how hard to brake when ``comfortable`` braking cannot avoid running into the leader; 0 when it can.

    Closing at ``speed - leader_speed`` with ``gap`` m to go (the leader holding its
    speed), stopping the approach ``EMERGENCY_MIN_GAP`` behind it takes
    ``closing^2 / (2 (gap - EMERGENCY_MIN_GAP))``. When that is more than ``comfortable``,
    the driver brakes at the larger of it and IDM's wish ``-wanted``, at most
    ``g.emergency_deceleration``.
    """
    closing = speed - leader_speed
    if closing <= 0.0:
        return 0.0
    room = gap - EMERGENCY_MIN_GAP
    needed = closing * closing / (2.0 * room) if room > 0.0 else float("inf")
    if needed <= comfortable:
        return 0.0
    hardest = g.emergency_deceleration
    wish = needed if needed > -wanted else -wanted
    return hardest if wish > hardest else wish
