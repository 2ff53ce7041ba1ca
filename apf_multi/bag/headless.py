"""The headless run as a bag: the same rosbag2 MCAP bag the ROS recorder writes, no DDS.

``apf-multi run SCENARIO --bag DIR`` calls :func:`write_run_bag`, so a sweep of thousands
of runs gets bags without a ROS graph. Per sample ``k`` (log time = header stamp = sim time
``t_k``), in this order:

* ``/clock`` (rosgraph_msgs/Clock);
* ``/NAME/odom`` for every robot (pose and actual velocities of sample ``k``);
* ``/supervisor/status`` (DiagnosticArray) when the scenario has a master (the ``sim``
  hosts the supervisor node then, enabled or not): master, enabled (the run's supervisor
  setting), boosting (this sample's command was boosted), boosts so far, done, stuck,
  reached, no_progress (the keys of :data:`apf_multi.wire.names.STATUS_KEYS`, by the
  supervisor node's rules). One per sample (the node publishes at 5 Hz and on every
  change of boosting);
* ``/NAME/cmd_vel_nav`` (the planner's command before the supervisor: ``v_nav``,
  ``w_cmd``) for the master, and for every other robot whose command a strategy changed
  (``vmin_all`` boosts them all), and ``/NAME/cmd_vel`` for every robot (the
  command sent to the base), for every sample but the last (which has no command);

and ``/obstacles`` (MarkerArray, transient-local QoS) once at t = 0. ``cmd_vel`` is Twist,
or TwistStamped (stamp = the odometry it answers) with ``cmd_vel_stamped=True``.
QoS written: what this package's publishers offer (reliable, volatile, keep_last 10;
``/obstacles`` transient_local depth 1).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from apf_multi.bag import messages as msgs
from apf_multi.bag.writer import (
    DEFAULT_QOS,
    LATCHED_QOS,
    BagWriter,
    resolve_bag_path,
    run_custom_data,
)
from apf_multi.core.runner import RunResult
from apf_multi.core.supervisor import MasterSupervisor, StuckDetector
from apf_multi.wire import names as wire_names

PROGRESS_STEP = 0.5  # m closer to its goal that counts as progress (the supervisor node's)
PROGRESS_WINDOW = 30.0  # s without progress -> no_progress (the node's default)


def _status_rows(result: RunResult, dist: np.ndarray) -> list[dict[str, str]]:
    """The supervisor's status at every sample, replayed from the trace: the same
    MasterSupervisor and StuckDetector the supervisor node runs."""
    scenario, trace = result.scenario, result.trace
    m = scenario.master_index
    assert m is not None
    names = trace.names
    tol = scenario.control.goal_tolerance
    sup = MasterSupervisor(scenario.supervisor.v_min, scenario.supervisor.d_min)
    stuck_det = StuckDetector(scenario.stuck, scenario.limits.v_max, scenario.supervisor.d_min)
    reached_mask = np.zeros(len(names), dtype=bool)
    best = np.full(len(names), np.inf)
    progress_at = np.zeros(len(names))
    rows = []
    last = len(trace.t) - 1
    for k in range(len(trace.t)):
        reached_mask |= dist[k] <= tol
        boosted = False
        if (result.supervisor and k < last and not reached_mask[m]
                and trace.v_nav is not None):
            _, boosted = sup.apply(float(trace.v_nav[k, m]), float(dist[k, m]))
        stuck = stuck_det.update(float(trace.t[k]), np.abs(trace.v[k]), dist[k])
        closer = dist[k] < best - PROGRESS_STEP
        best = np.where(closer, dist[k], best)
        progress_at = np.where(closer, trace.t[k], progress_at)
        no_progress = ~reached_mask & (trace.t[k] - progress_at > PROGRESS_WINDOW)
        rows.append(msgs.status_values(
            master=names[m], enabled=result.supervisor, boosting=bool(boosted),
            boosts=sup.boosts, done=sup.done,
            stuck=[n for n, s in zip(names, stuck, strict=True) if s],
            reached=[n for n, r in zip(names, reached_mask, strict=True) if r],
            no_progress=[n for n, p in zip(names, no_progress, strict=True) if p]))
    return rows


def write_run_bag(result: RunResult, bag_dir: str | os.PathLike[str], *,
                  cmd_vel_stamped: bool = False, odom_frame: str = "odom") -> Path:
    """Write ``result`` as a bag; returns the bag folder.

    ``bag_dir``: an existing folder (e.g. ``bags/``) or a path ending in ``/`` is a parent,
    and the bag is made in it as ``<scenario>_<YYYYmmdd-HHMMSS>`` (``_2``, ... if taken); a
    path that does not exist is the bag folder itself; an existing bag is never overwritten
    (:class:`~apf_multi.errors.BagError`).
    """
    scenario, trace = result.scenario, result.trace
    path = resolve_bag_path(bag_dir, scenario.name)
    names = trace.names
    n_samples = len(trace.t)
    stamps = np.round(np.asarray(trace.t, dtype=float) * 1e9).astype(np.int64)
    master = scenario.master_index
    cmd_type = msgs.TWIST_STAMPED if cmd_vel_stamped else msgs.TWIST

    def commands(v: np.ndarray, w: np.ndarray) -> list[bytes | None]:
        ok = ~(np.isnan(v) | np.isnan(w))
        vv, ww = np.where(ok, v, 0.0), np.where(ok, w, 0.0)
        data = (msgs.twist_stamped_batch(stamps, vv, ww) if cmd_vel_stamped
                else msgs.twist_batch(vv, ww))
        return [d if good else None for d, good in zip(data, ok, strict=True)]

    odom = [msgs.odometry_batch(stamps, trace.pose[:, i, 0], trace.pose[:, i, 1],
                                trace.pose[:, i, 2], trace.v[:, i], trace.w[:, i],
                                odom_frame, wire_names.base_frame(name))
            for i, name in enumerate(names)]
    v_cmd, w_cmd = trace.v_cmd, trace.w_cmd
    have_cmd = v_cmd is not None and w_cmd is not None
    cmd = ([commands(v_cmd[:, i], w_cmd[:, i]) for i in range(len(names))]
           if v_cmd is not None and w_cmd is not None else [])
    v_nav = trace.v_nav
    nav: dict[int, list[bytes | None]] = {}
    if v_cmd is not None and w_cmd is not None and v_nav is not None:
        changed = np.any(~np.isnan(v_nav) & (v_nav != v_cmd), axis=0)
        nav_robots = sorted({i for i in range(len(names)) if changed[i]}
                            | ({master} if master is not None else set()))
        nav = {i: commands(v_nav[:, i], w_cmd[:, i]) for i in nav_robots}
    clocks = msgs.clock_batch(stamps)
    status: list[bytes] = []
    if master is not None:
        dist = np.linalg.norm(trace.pose[:, :, :2] - scenario.goals[None, :, :], axis=2)
        status = [msgs.supervisor_status(int(s), row)
                  for s, row in zip(stamps, _status_rows(result, dist), strict=True)]

    with BagWriter(path, custom_data=run_custom_data(scenario.text, result.supervisor,
                                                     scenario.name),
                   flush_period=None, auto_flush=False) as bag:
        wn = wire_names
        ch_clock = bag.add_topic(wn.CLOCK_TOPIC, msgs.CLOCK, [DEFAULT_QOS])
        ch_obst = bag.add_topic(wn.OBSTACLES_TOPIC, msgs.MARKER_ARRAY, [LATCHED_QOS])
        ch_odom = [bag.add_topic(wn.odom_topic(n), msgs.ODOMETRY, [DEFAULT_QOS])
                   for n in names]
        ch_status = (bag.add_topic(wn.STATUS_TOPIC, msgs.DIAGNOSTIC_ARRAY, [DEFAULT_QOS])
                     if status else None)
        ch_nav = {i: bag.add_topic(wn.cmd_vel_nav_topic(names[i]), cmd_type, [DEFAULT_QOS])
                  for i in nav}
        ch_cmd = [bag.add_topic(wn.cmd_vel_topic(n), cmd_type, [DEFAULT_QOS]) for n in names
                  ] if have_cmd else []
        write = bag.write
        start = int(stamps[0]) if n_samples else 0
        write(ch_obst, start, msgs.obstacle_markers(scenario.obstacle_specs, start, odom_frame))
        for k in range(n_samples):
            t = int(stamps[k])
            write(ch_clock, t, clocks[k])
            for ch, data in zip(ch_odom, odom, strict=True):
                write(ch, t, data[k])
            if ch_status is not None:
                write(ch_status, t, status[k])
            for i, ch in ch_nav.items():
                nav_k = nav[i][k]
                if nav_k is not None:
                    write(ch, t, nav_k)
            for ch, commands_of in zip(ch_cmd, cmd, strict=True):
                cmd_k = commands_of[k]
                if cmd_k is not None:
                    write(ch, t, cmd_k)
    return path
