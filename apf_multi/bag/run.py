"""Rebuild a run from a bag: per-robot odometry as a core ``Trace``, plus what the bag says
about obstacles, goals, the supervisor and its boosts, each with where it came from.

The data decide; a scenario (the one the bag carries, or ``--scenario FILE``) only fills
in what the bag lacks:

* **robots**: the scenario's, in its order (robot ``NAME`` needs ``/NAME/odom``); without a
  scenario every ``/NAME/odom`` (nav_msgs/Odometry) of the bag, sorted by name;
* **time**: each message's ``header.stamp``. If a robot's stamps are missing (zero more
  than once, or mostly repeated: an unstamped driver) every robot is timed by the bag's
  receive times instead, said once in a note. Stamps that look like wall-clock time (over
  1e8 s) are made relative to the first sample; stamps within 1 us of a multiple of the
  scenario step are snapped to ``k * step`` (the headless runner's value);
* **samples**: when every robot has the same stamps (the simulator stamps all robots with
  one sim time) those are the samples. Otherwise every robot is resampled by linear
  interpolation onto one grid from the latest first stamp to the LATEST last stamp (the
  median stamp interval apart, the last stamp always included), so every robot's final
  sample is on it; a robot whose odometry ends earlier is held at its last pose (a note
  says for how long). Headings are interpolated unwrapped;
* **obstacles**: the bag's last ``/obstacles`` MarkerArray (the convention of
  :mod:`apf_multi.wire.markers`) when it has one, else the scenario's, else none;
* **goals**: the LAST ``/NAME/goal_pose`` (frame ``odom``) of each robot, else the
  scenario's, else unknown (goal metrics are then null). A goal changed mid-run is applied
  to the whole run;
* **supervisor**: the bag's ``apf_multi.supervisor`` custom_data, else the ``enabled`` key of
  its last ``/supervisor/status``, else the scenario's setting, else unknown;
* **boosts**: the number of master ``/MASTER/cmd_vel`` messages whose ``linear.x`` exceeds
  that of the matching ``/MASTER/cmd_vel_nav`` (matched by recording order: the strategy
  raised the planner's speed; a command below it, a governor's cap, is no boost); with
  several robots' ``cmd_vel_nav`` (a strategy boosting every robot) the samples at which
  any exceeds, as ``apf-multi run`` counts. Without those topics, the last ``boosts`` of
  ``/supervisor/status``; without that, null, with the reason;
* **radii, speed limits, stuck rule**: the scenario's; without one, radii are unknown (so
  separations are centre distances and collisions / clearances null), v_max is each
  robot's largest recorded speed and the stuck rule takes its defaults;
* **a fleet** (the bag's scenario is a fleet file, or one is given): each robot's topics
  are the fleet's (its odometry and cmd_vel), its poses are put in the fleet frame by the
  fleet's pose source (:mod:`apf_multi.bag.placement`), and goals and obstacles are
  expected in the fleet frame;
* **cut short**: a bag repaired after its recorder died (``apf-multi bag repair``), or a bag
  carrying its scenario that ends before the scenario's duration with robots short of
  their goals, says so with the time it ends.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from apf_multi.bag import placement
from apf_multi.bag.decode import RawMessages, TopicArrays, read_bag
from apf_multi.bag.sources import Source, TopicInfo, open_bag, reason
from apf_multi.core.control import ControlGains
from apf_multi.core.frames import quaternion_to_yaw
from apf_multi.core.geometry import Obstacles
from apf_multi.core.metrics import summarize
from apf_multi.core.scenario import RobotSpec, Scenario
from apf_multi.core.trace import Trace
from apf_multi.errors import BagError, UsageError
from apf_multi.fleet import se2
from apf_multi.fleet.fleetfile import (
    FleetConfig,
    load_scenario_or_fleet_config,
    parse_scenario_or_fleet_text,
)
from apf_multi.wire import markers as wire_markers
from apf_multi.wire.checks import BadMessage
from apf_multi.wire.names import (
    COMMAND_TYPES,
    DIAGNOSTIC_ARRAY,
    MARKER_ARRAY,
    MCAP_METADATA_NAME,
    OBSTACLES_TOPIC,
    ODOM_FRAME,
    ODOMETRY,
    POSE_STAMPED,
    REPAIRED_KEY,
    SCENARIO_KEY,
    SCENARIO_NAME_KEY,
    STATUS_TOPIC,
    SUPERVISOR_KEY,
    TWIST_STAMPED,
    cmd_vel_nav_topic,
    cmd_vel_topic,
    goal_topic,
    odom_topic,
    robot_of_odom_topic,
)
from apf_multi.wire.poses import decode_pose_stamped
from apf_multi.wire.status import decode_status, supervisor_values

SNAP_TOLERANCE_NS = 1000
WALL_CLOCK_S = 1e8
LONG_READ = 200_000  # messages; a progress bar is shown beyond this even without a tty
BAR_DELAY = 1.0  # s; the bar appears once a read has lasted this long
FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass
class RecordedRun:
    """What a bag says about a run, ready for :func:`summarize_run`."""

    path: Path
    scenario: Scenario  # the scenario given or carried, or one made of the bag's data
    supervisor: bool | None
    trace: Trace
    goals: FloatArray  # (N, 2); +inf where unknown
    boosts: int | None
    resampled: bool
    odometry_messages: int
    scenario_from: str | None  # "bag", the file given, or None (no scenario)
    sources: dict[str, Any] = field(default_factory=dict)
    radii_known: bool = True
    cut_short: dict[str, Any] | None = None
    notes: list[str] = field(default_factory=list)

    @property
    def goals_known(self) -> NDArray[np.bool_]:
        known: NDArray[np.bool_] = np.asarray(np.isfinite(self.goals).all(axis=1), bool)
        return known


# ---------------------------------------------------------------------------------------
# scenario


def _scenario_for(source: Source, scenario: Scenario | FleetConfig | str | Path | None
                  ) -> tuple[Scenario | None, FleetConfig | None, str | None, list[str]]:
    """The scenario (given, else the bag's), the fleet when it is a fleet file's, where it
    came from, notes."""
    notes: list[str] = []
    embedded = source.custom.get(SCENARIO_KEY)
    if scenario is not None:
        given = (scenario if isinstance(scenario, Scenario | FleetConfig)
                 else load_scenario_or_fleet_config(scenario))
        fleet = given if isinstance(given, FleetConfig) else None
        chosen = given.scenario if isinstance(given, FleetConfig) else given
        if embedded and embedded.strip() != chosen.text.strip():
            notes.append("the bag carries a different scenario; using the one given")
        return chosen, fleet, str(chosen.source), notes
    if not embedded:
        return None, None, None, notes
    name = source.custom.get(SCENARIO_NAME_KEY) or "scenario"
    try:
        parsed, fleet = parse_scenario_or_fleet_text(
            embedded, f"{source.path}[{SCENARIO_KEY}]", default_name=name)
    except UsageError as exc:
        raise BagError(f"the scenario stored in the bag is invalid: {exc}") from None
    return parsed, fleet, "bag", notes


@dataclass(frozen=True)
class _Wiring:
    """The topics a robot's run is read from: this package's names, or a fleet file's."""

    odom: str
    cmd_vel: str
    cmd_vel_nav: str  # the planner's command before the supervisor (absent: no pair)
    goal: str


def _wirings(names: list[str], fleet: FleetConfig | None) -> list[_Wiring]:
    if fleet is None:
        return [_Wiring(odom_topic(n), cmd_vel_topic(n), cmd_vel_nav_topic(n), goal_topic(n))
                for n in names]
    # every robot's /NAME/cmd_vel_nav, not only the filtered master's
    # (FleetConfig.planner_output): a headless run of the fleet file records each planner's
    # command there, and a live fleet has the master's alone (an absent topic: no pair)
    return [_Wiring(fleet.robot(n).odom_topic, fleet.robot(n).cmd_vel_topic,
                    cmd_vel_nav_topic(n), goal_topic(n)) for n in names]


def _robot_names(source: Source, scenario: Scenario | None, fleet: FleetConfig | None
                 ) -> list[str]:
    odometry = sorted(t for t, i in source.topics.items() if i.msgtype == ODOMETRY)
    if scenario is None:
        names = [n for n in (robot_of_odom_topic(t) for t in odometry) if n is not None]
        if not names:
            have = ", ".join(sorted(source.topics)) or "none"
            raise BagError(f"{source.path}: no robot odometry in the bag (no /NAME/odom of "
                           f"type {ODOMETRY}; topics: {have})")
        return names
    topics = [w.odom for w in _wirings(scenario.names, fleet)]
    missing = [t for t in topics if t not in source.topics]
    if missing:
        raise BagError(f"{source.path}: no odometry for {', '.join(missing)} "
                       f"(odometry topics in the bag: {', '.join(odometry) or 'none'})")
    for t in topics:
        if source.topics[t].msgtype != ODOMETRY:
            raise BagError(f"{source.path}: {t} has type {source.topics[t].msgtype}, "
                           f"expected {ODOMETRY}")
    return list(scenario.names)


# ---------------------------------------------------------------------------------------
# reading


class _DelayedBar:
    """A tqdm bar on stderr that appears once the read has taken :data:`BAR_DELAY` seconds
    (tqdm's ``delay``): a read over sooner prints nothing and never imports tqdm (~40 ms of
    start-up)."""

    def __init__(self, total: int, label: str) -> None:
        self.total, self.label, self.done = total, label, 0
        self.began = time.perf_counter()
        self.bar: Any = None

    def update(self, n: int) -> None:
        self.done += n
        if self.bar is not None:
            self.bar.update(n)
        elif time.perf_counter() - self.began >= BAR_DELAY:
            from tqdm import tqdm

            self.bar = tqdm(total=self.total, initial=self.done, unit="msg", unit_scale=True,
                            desc=self.label, file=sys.stderr, leave=False, dynamic_ncols=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _progress_bar(total: int, label: str) -> tuple[Any, Any]:
    if not (sys.stderr.isatty() or total >= LONG_READ):
        return None, None
    bar = _DelayedBar(total, label)
    return bar.update, bar


def read_run(path: str | Path, scenario: Scenario | FleetConfig | str | Path | None = None,
             progress: bool | None = None) -> RecordedRun:
    """Open a bag and rebuild the run (see the module docstring for the rules).

    ``scenario`` (a Scenario, a FleetConfig, or a scenario or fleet file) overrides the one
    the bag carries; a fleet's odometry is put in the fleet frame
    (:mod:`apf_multi.bag.placement`). ``progress``:
    None = a tqdm bar on stderr if it is a tty or the read is long, from :data:`BAR_DELAY`
    seconds into the read on; False = never.
    """
    source = open_bag(path)
    try:
        return _read(source, Path(path), scenario, progress)
    finally:
        source.close()


def _read(source: Source, path: Path, scenario_in: Scenario | FleetConfig | str | Path | None,
          progress: bool | None) -> RecordedRun:
    scenario, fleet, origin, notes = _scenario_for(source, scenario_in)
    names = _robot_names(source, scenario, fleet)
    wirings = _wirings(names, fleet)
    odom_topics = [w.odom for w in wirings]
    cmd_topics = {t for w in wirings for t in (w.cmd_vel, w.cmd_vel_nav)
                  if source.topics.get(t, TopicInfo("", 0)).msgtype in COMMAND_TYPES}
    wanted = set(odom_topics) | cmd_topics
    small = ({w.goal for w in wirings} | {OBSTACLES_TOPIC, STATUS_TOPIC}
             | set(placement.pose_topics(fleet)))
    small = {t for t in small if t in source.topics}
    total = sum(source.topics[t].count for t in wanted | small)
    update, bar = (None, None) if progress is False else _progress_bar(total, "reading")
    try:
        arrays, raw = read_bag(source, wanted, small, update)
    finally:
        if bar is not None:
            bar.close()
    empty = [t for t in odom_topics if t not in arrays or not len(arrays[t])]
    if empty:
        raise BagError(f"{source.path}: no odometry messages on {', '.join(empty)}")
    odoms = [arrays[t] for t in odom_topics]
    sources: dict[str, Any] = {"scenario": "bag custom_data" if origin == "bag" else origin}

    times, time_note = _choose_times(odoms, odom_topics)
    sources["sim_time"] = ("bag odometry receive times" if time_note
                           else "bag odometry header.stamp")
    if time_note:
        notes.append(time_note)
    step = scenario.step if scenario is not None else None
    trace, resampled, stamps, hold_notes = _build_trace(names, odoms, times, step)
    notes += hold_notes
    if resampled:
        notes.append("robots' odometry stamps do not align: resampled onto a common "
                     f"grid of {len(trace.t)} samples by linear interpolation")
    frame = ODOM_FRAME
    if fleet is not None:
        frame = fleet.frame
        sources["poses"] = placement.place(trace, stamps, fleet, source, raw, notes,
                                           by_receive_time=bool(time_note))
    else:
        notes += placement.unplaced_hint(source)

    goals, goal_sources, goal_notes = _goals(source, wirings, scenario, raw, frame)
    notes += goal_notes
    obstacles, obstacle_specs, obstacle_source, obstacle_notes = _obstacles(source, scenario,
                                                                            raw, frame)
    notes += obstacle_notes
    status = _last_status(source, notes, raw)
    supervisor, supervisor_source = _supervisor_flag(source, scenario, status)
    sources["supervisor"] = supervisor_source
    boosts, boost_source = _attach_commands(trace, stamps, wirings, arrays, status)
    sources["boosts"] = boost_source

    radii_known = scenario is not None
    effective = _effective_scenario(scenario, names, trace, goals, obstacles, obstacle_specs,
                                    path)
    rs = "scenario" if radii_known else None
    sources["collisions"] = (f"obstacles: {obstacle_source}; radii: scenario" if radii_known
                             else "unknown: robot radii unknown (no scenario)")
    sources["min_separation"] = ("radii: scenario" if radii_known
                                 else "centre distance: robot radii unknown (no scenario)")
    sources["local_minimum"] = "stuck intervals"
    stuck_from = ("v_max, stuck rule: scenario" if scenario is not None else
                  "v_max: largest recorded speed; stuck rule: defaults (no scenario)")
    sources["robots"] = {
        n: {"path_length": f"bag {wirings[i].odom}",
            "reached": goal_sources[i],
            "min_obstacle_clearance": (f"obstacles: {obstacle_source}; radius: {rs}"
                                       if rs and obstacle_source != "none"
                                       else "unknown: " + ("no obstacles known"
                                                           if rs else "radius unknown")),
            "stuck_intervals": stuck_from}
        for i, n in enumerate(names)}
    run = RecordedRun(path, effective, supervisor, trace, goals, boosts, resampled,
                      sum(len(a) for a in odoms), origin, sources, radii_known, None, notes)
    run.cut_short = _cut_short(source, run, scenario, origin)
    if run.cut_short is not None:
        notes.append(f"the recording was cut short: it ends at {run.cut_short['ends_at']:.2f} "
                     f"s ({run.cut_short['reason']})")
    return run


# ---------------------------------------------------------------------------------------
# time


def _stamps_missing(stamps: IntArray) -> bool:
    """Zero more than once (an unstamped driver), or more than half the messages repeating
    the stamp before them (a driver that stamps rarely)."""
    if len(stamps) < 2:
        return False
    zeros = int(np.count_nonzero(stamps == 0))
    repeats = int(np.count_nonzero(stamps[1:] == stamps[:-1]))
    return zeros > 1 or repeats * 2 > len(stamps)


def _choose_times(odoms: list[TopicArrays], topics: list[str]) -> tuple[list[IntArray], str]:
    bad = [t for a, t in zip(odoms, topics, strict=True) if _stamps_missing(a.stamp_ns)]
    if not bad:
        return [a.stamp_ns for a in odoms], ""
    counts = ", ".join(f"{t}: {int(np.count_nonzero(a.stamp_ns == 0))} zero of {len(a)}"
                       for a, t in zip(odoms, topics, strict=True) if t in bad)
    return [a.log_time for a in odoms], (
        f"odometry header stamps missing or zero ({counts}): every robot is timed by the "
        "bag's receive times instead")


def _dedupe_sorted(stamps: IntArray) -> IntArray | slice:
    """What sorts by stamp, keeping the first message of each stamp: indices, or the slice
    of everything when the stamps already increase (the usual case: no copy)."""
    if len(stamps) < 2 or np.all(stamps[1:] > stamps[:-1]):
        return slice(None)
    order = np.argsort(stamps, kind="stable")
    s = stamps[order]
    keep = np.concatenate([[True], s[1:] != s[:-1]])
    kept: IntArray = order[keep]
    return kept


def _times(stamps_ns: IntArray, step: float | None) -> FloatArray:
    """Seconds; snapped to ``k * step`` (as the runner computes it) when every stamp is
    within SNAP_TOLERANCE_NS of that grid."""
    if step is not None:
        step_ns = step * 1e9
        k = np.rint(stamps_ns / step_ns)
        if np.all(np.abs(stamps_ns - k * step_ns) <= SNAP_TOLERANCE_NS):
            return k * step
    return (stamps_ns // 1_000_000_000) + (stamps_ns % 1_000_000_000) / 1e9


Samples = tuple[IntArray, FloatArray, FloatArray, FloatArray, FloatArray]


def _build_trace(names: list[str], odoms: list[TopicArrays], times: list[IntArray],
                 step: float | None) -> tuple[Trace, bool, IntArray, list[str]]:
    """The trace of the robots' odometry; also the sample stamps (ns) it uses."""
    per_robot: list[Samples] = []
    for arr, stamps in zip(odoms, times, strict=True):
        assert arr.position is not None and arr.orientation is not None
        idx = _dedupe_sorted(stamps)
        per_robot.append((stamps[idx], arr.position[idx], arr.orientation[idx],
                          arr.linear[idx, 0], arr.angular[idx, 2]))
    first = per_robot[0][0]
    aligned = all(len(r[0]) == len(first) and np.array_equal(r[0], first) for r in per_robot)
    notes: list[str] = []
    if aligned:
        stamps = first
        # each robot's x, y, yaw, v, w as contiguous rows, then one transposing copy per
        # column of the (T, N) arrays (in a new process, where the memory is cold, this is
        # faster than writing the trace's strided columns robot by robot: 76 against
        # 109 ms for 10 robots x 100k samples)
        rows = np.empty((5, len(per_robot), len(stamps)))
        for i, (_, position, quat, lin, ang) in enumerate(per_robot):
            rows[0, i] = position[:, 0]
            rows[1, i] = position[:, 1]
            rows[2, i] = quaternion_to_yaw(quat[:, 0], quat[:, 1], quat[:, 2], quat[:, 3])
            rows[3, i] = lin
            rows[4, i] = ang
        pose = np.empty((len(stamps), len(per_robot), 3))
        for c in range(3):
            pose[:, :, c] = rows[c].T
        v, w = np.ascontiguousarray(rows[3].T), np.ascontiguousarray(rows[4].T)
    else:
        stamps, pose, v, w = _resample(per_robot)
        end = int(stamps[-1])
        for name, r in zip(names, per_robot, strict=True):
            held = (end - int(r[0][-1])) / 1e9
            if held > 0:
                notes.append(f"{name}'s odometry ends {held:.3f} s before the last sample: "
                             "held at its last pose")
    base = stamps[0] if len(stamps) and stamps[0] / 1e9 > WALL_CLOCK_S else 0
    t = _times(stamps - base, step)
    trace = Trace(names, t, pose, v, w, np.zeros(len(t), dtype=bool))
    return trace, not aligned, stamps, notes


def _resample(per_robot: list[Samples]) -> tuple[IntArray, FloatArray, FloatArray, FloatArray]:
    start = max(int(r[0][0]) for r in per_robot)
    stop = max(int(r[0][-1]) for r in per_robot)
    steps = [np.diff(r[0]) for r in per_robot if len(r[0]) > 1]
    diffs = np.concatenate(steps) if steps else np.zeros(1, np.int64)
    diffs = diffs[diffs > 0]
    if any(int(r[0][-1]) < start for r in per_robot) or not len(diffs):
        raise BagError("the robots' odometry does not overlap in time; cannot align samples")
    dt = max(1, int(np.median(diffs)))
    grid = start + dt * np.arange((stop - start) // dt + 1, dtype=np.int64)
    if grid[-1] != stop:
        grid = np.append(grid, stop)  # every robot's last sample is on the grid
    tg = (grid - start) / 1e9
    cols = []
    for stamps, pos, quat, lin, ang in per_robot:
        ts = (stamps - start) / 1e9
        own = np.column_stack((pos[:, 0], pos[:, 1], quaternion_to_yaw(*quat.T)))
        cols.append((se2.interpolate(ts, own, tg), np.interp(tg, ts, lin),
                     np.interp(tg, ts, ang)))
    pose = np.stack([c[0] for c in cols], 1)
    v = np.stack([c[1] for c in cols], 1)
    w = np.stack([c[2] for c in cols], 1)
    return grid, pose, v, w


# ---------------------------------------------------------------------------------------
# goals, obstacles, status


def _messages(raw: RawMessages, topics: set[str]) -> list[tuple[str, bytes]]:
    """``(topic, bytes)`` of ``topics`` in time order (each topic in recording order)."""
    merged = [(t, topic, data) for topic in topics for t, data in raw.get(topic, [])]
    merged.sort(key=lambda m: m[0])
    return [(topic, data) for _, topic, data in merged]


def _goals(source: Source, wirings: list[_Wiring], scenario: Scenario | None,
           raw: RawMessages, frame: str) -> tuple[FloatArray, list[str], list[str]]:
    """Each robot's last goal_pose in ``frame``, else the scenario's goal, else unknown."""
    n = len(wirings)
    goals = np.full((n, 2), np.inf)
    origin = ["unknown: no goal_pose in the bag and no scenario"] * n
    if scenario is not None:
        goals[:] = scenario.goals
        origin = ["goal: scenario"] * n
    notes: list[str] = []
    topics = {w.goal: i for i, w in enumerate(wirings)}
    present = {t for t in topics if source.topics.get(t, TopicInfo("", 0)).msgtype
               == POSE_STAMPED}
    last: dict[str, tuple[float, float]] = {}
    for topic, data in _messages(raw, present):
        try:
            _, goal_frame, x, y, _ = decode_pose_stamped(data)
        except BadMessage as exc:
            raise BagError(f"{source.path}: a goal on {topic} cannot be decoded ({exc})"
                           ) from None
        if goal_frame not in (frame, ""):
            notes.append(f"ignored a goal on {topic} in frame {goal_frame!r} (goals must "
                         f"be in {frame!r})")
            continue
        last[topic] = (x, y)
    for topic, (x, y) in last.items():
        i = topics[topic]
        goals[i] = (x, y)
        origin[i] = f"goal: bag {topic} (the last one)"
        if scenario is not None:
            notes.append(f"goal of {scenario.names[i]} taken from the last {topic}: "
                         f"({x:.3f}, {y:.3f}) (applied to the whole run)")
    return goals, origin, notes


def _obstacles(source: Source, scenario: Scenario | None, raw: RawMessages, frame: str
               ) -> tuple[Obstacles, tuple[dict[str, Any], ...], str, list[str]]:
    notes: list[str] = []
    specs: list[dict[str, Any]] | None = None
    if source.topics.get(OBSTACLES_TOPIC, TopicInfo("", 0)).msgtype == MARKER_ARRAY:
        last = None
        for _, data in _messages(raw, {OBSTACLES_TOPIC}):
            last = data
        if last is not None:
            try:
                msg = source.deserialize(last, MARKER_ARRAY)
                specs = wire_markers.specs_from_markers(msg.markers, frame)
            except BadMessage as exc:
                notes.append(f"{OBSTACLES_TOPIC} in the bag not used ({exc})")
            except Exception as exc:  # noqa: BLE001 - rosbags' deserializer errors
                notes.append(f"{OBSTACLES_TOPIC} in the bag cannot be decoded ({reason(exc)})")
    if specs is not None:
        return (wire_markers.specs_to_obstacles(specs), tuple(specs),
                f"bag {OBSTACLES_TOPIC}", notes)
    if scenario is not None:
        return scenario.obstacles, scenario.obstacle_specs, "scenario", notes
    return Obstacles(), (), "none", notes


def _last_status(source: Source, notes: list[str], raw: RawMessages) -> dict[str, str] | None:
    if source.topics.get(STATUS_TOPIC, TopicInfo("", 0)).msgtype != DIAGNOSTIC_ARRAY:
        return None
    values = None
    for _, data in _messages(raw, {STATUS_TOPIC}):
        try:
            found = supervisor_values(decode_status(data))
        except BadMessage as exc:
            notes.append(f"a {STATUS_TOPIC} message cannot be decoded ({exc})")
            continue
        values = found if found is not None else values
    return values


def _flag(raw: str) -> bool:
    return raw.strip().lower() in ("true", "1", "yes", "on")


def _supervisor_flag(source: Source, scenario: Scenario | None,
                     status: dict[str, str] | None) -> tuple[bool | None, str]:
    raw = source.custom.get(SUPERVISOR_KEY)
    if raw is not None:
        return _flag(raw), f"bag custom_data {SUPERVISOR_KEY}"
    if status is not None and "enabled" in status:
        return _flag(status["enabled"]), f"bag {STATUS_TOPIC} (enabled)"
    if scenario is not None:
        return bool(scenario.supervisor.enabled), "scenario"
    return None, "unknown: no supervisor setting in the bag and no scenario"


# ---------------------------------------------------------------------------------------
# commands


def _place(values: FloatArray, msgtype: str, msg_stamps: IntArray, stamps: IntArray
           ) -> FloatArray:
    """Commands on samples: by stamp (TwistStamped, nearest sample) or by order (Twist)."""
    out = np.full(len(stamps), np.nan)
    if not len(values) or not len(stamps):
        return out
    if msgtype == TWIST_STAMPED and np.any(msg_stamps != 0):
        pos = np.clip(np.searchsorted(stamps, msg_stamps), 0, len(stamps) - 1)
        prev = np.clip(pos - 1, 0, len(stamps) - 1)
        nearer = np.abs(stamps[prev] - msg_stamps) < np.abs(stamps[pos] - msg_stamps)
        out[np.where(nearer, prev, pos)] = values
        return out
    n = min(len(values), len(stamps))
    out[:n] = values[:n]
    return out


def _attach_commands(trace: Trace, stamps: IntArray, wirings: list[_Wiring],
                     arrays: dict[str, TopicArrays], status: dict[str, str] | None
                     ) -> tuple[int | None, str]:
    """Fill ``v_cmd``/``w_cmd``/``v_nav``/``boosted`` from the command topics; return the
    boosts and where they came from."""
    n_t = len(trace.t)
    names = trace.names
    cmds = [arrays.get(w.cmd_vel) for w in wirings]
    if any(c is not None for c in cmds):
        trace.v_cmd = np.full((n_t, len(names)), np.nan)
        trace.w_cmd = np.full((n_t, len(names)), np.nan)
        for i, c in enumerate(cmds):
            if c is not None:
                trace.v_cmd[:, i] = _place(c.linear[:, 0], c.msgtype, c.stamp_ns, stamps)
                trace.w_cmd[:, i] = _place(c.angular[:, 2], c.msgtype, c.stamp_ns, stamps)
        trace.v_nav = trace.v_cmd.copy()
    flags = np.zeros(n_t, dtype=bool)
    differing = 0
    pairs: list[int] = []
    for i in range(len(names)):
        nav, cmd = arrays.get(wirings[i].cmd_vel_nav), cmds[i]
        if nav is None or cmd is None:
            continue
        pairs.append(i)
        n = min(len(nav), len(cmd))
        a, b = cmd.linear[:n, 0], nav.linear[:n, 0]
        # a boost RAISES the planner's speed; a command below it (a governor's cap) is none
        differs = a > b
        differing += int(np.count_nonzero(differs))
        if trace.v_nav is not None:
            trace.v_nav[:, i] = _place(nav.linear[:, 0], nav.msgtype, nav.stamp_ns, stamps)
        placed = _place(differs.astype(float), cmd.msgtype, cmd.stamp_ns[:n], stamps)
        flags |= np.nan_to_num(placed, nan=0.0) > 0
    trace.boosted = flags
    if pairs:
        topics = ", ".join(f"{wirings[i].cmd_vel_nav} vs {wirings[i].cmd_vel}" for i in pairs)
        # one robot: its raised messages; several: samples with any boost (`run`'s count)
        return (differing if len(pairs) == 1 else int(flags.sum())), f"bag {topics}"
    if status is not None and status.get("boosts", "").isdigit():
        return int(status["boosts"]), f"bag {STATUS_TOPIC} (the last boosts)"
    return None, ("unknown: the bag has no /MASTER/cmd_vel_nav and /MASTER/cmd_vel pair "
                  f"and no {STATUS_TOPIC}")


# ---------------------------------------------------------------------------------------
# the scenario the summary uses, and the summary


def _effective_scenario(scenario: Scenario | None, names: list[str], trace: Trace,
                        goals: FloatArray, obstacles: Obstacles,
                        specs: tuple[dict[str, Any], ...], path: Path) -> Scenario:
    """The scenario with the bag's obstacles; without a scenario one made of the bag's data
    (radius 0: centre distances; v_max = the largest recorded speed)."""
    if scenario is not None:
        return replace(scenario, obstacles=obstacles, obstacle_specs=specs)
    robots = []
    for i, name in enumerate(names):
        x, y, th = (float(c) for c in trace.pose[0, i])
        speed = float(np.nanmax(np.abs(trace.v[:, i]))) if len(trace.t) else 0.0
        robots.append(RobotSpec(name=name, start=(x, y, th), goal=(0.0, 0.0), radius=0.0,
                                v_max=speed if speed > 0 else math.inf))
    name = path.name[:-len(path.suffix)] if path.suffix else path.name
    return Scenario(name=name, robots=tuple(robots), obstacles=obstacles,
                    obstacle_specs=specs, control=ControlGains(), source=str(path))


def _cut_short(source: Source, run: RecordedRun, scenario: Scenario | None,
               origin: str | None) -> dict[str, Any] | None:
    ends_at = float(run.trace.t[-1]) if len(run.trace.t) else 0.0
    repaired = source.custom.get(REPAIRED_KEY)
    if repaired:
        return {"ends_at": ends_at, "reason": repaired}
    if scenario is None or origin != "bag" or not len(run.trace.t):
        return None
    sim = float(run.trace.t[-1] - run.trace.t[0])
    if sim >= scenario.duration - 1.5 * scenario.step:
        return None
    dist = np.linalg.norm(run.trace.pose[-1, :, :2] - run.goals, axis=1)
    if np.all(dist <= scenario.control.goal_tolerance):
        return None
    return {"ends_at": ends_at,
            "reason": f"before the scenario's duration ({scenario.duration:g} s) with robots "
                      "short of their goals"}


def summarize_run(run: RecordedRun) -> dict[str, Any]:
    """The summary of ``apf-multi run --json`` for a recorded run, plus ``sources`` (where
    each key came from) and, for a cut-short bag, ``cut_short``. Keys whose inputs the bag
    lacks are null (``sources`` says why)."""
    goals = np.where(np.isfinite(run.goals), run.goals, 1e100)  # far: never reached
    result = summarize(run.trace, run.scenario, bool(run.supervisor), 0.0, goals=goals,
                       boosts=run.boosts if run.boosts is not None else 0)
    summary: dict[str, Any] = result.to_dict()
    summary["supervisor"] = run.supervisor
    summary["boosts"] = run.boosts
    if not run.radii_known:
        summary["collisions"] = None
    known = run.goals_known
    robots = {name: r.to_dict() for name, r in result.robots.items()}
    for i, robot in enumerate(robots.values()):
        if not known[i]:
            robot["reached"] = None
            robot["time_to_goal"] = None
            robot["final_distance_to_goal"] = None
        if not run.radii_known:
            robot["min_obstacle_clearance"] = None
    summary["robots"] = robots
    sources = dict(run.sources)
    sources["wall_time"] = "this analysis (opening, reading, decoding, summarising the bag)"
    if "deadlocks" in summary:
        sources["deadlocks"] = "stuck intervals"
    summary["sources"] = sources
    if run.cut_short is not None:
        summary["cut_short"] = run.cut_short
    return summary


__all__ = ["RecordedRun", "read_run", "summarize_run", "MCAP_METADATA_NAME"]
