"""Parameter declaration with descriptors, ranges, read-only flags and checked updates.

Each node lists its parameters as :class:`Param` specs and calls :func:`declare`. That

* declares every parameter with a ``ParameterDescriptor`` (description, constraints text,
  ``FloatingPointRange`` / ``IntegerRange``, ``read_only``), so ``ros2 param describe``
  shows them and rclpy itself refuses out-of-range values and writes to read-only ones;
* installs an on-set-parameters callback that refuses, with a reason, what a range cannot
  say (NaN or infinity, zero for a strictly positive gain, a bad choice or name), exactly
  the way ``ros2 param set`` reports a refusal ("Setting parameter failed: <reason>");
* coerces integers given for double parameters (``-p cmd_timeout:=1``, ``ros2 param set
  ... 1``) instead of failing on "wrong parameter type";
* turns a bad value from the command line or a ``--params-file`` into a
  :class:`ParameterError` (a UsageError: the executable prints it and exits 2).

Accepted runtime changes reach the node through ``on_change(name, value)``.
"""

from __future__ import annotations

import array
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

from apf_multi.errors import UsageError


class ParameterError(UsageError):
    """A parameter value given at start-up that the node cannot use."""


Check = Callable[[Any], str | None]
"""Returns the reason a value is refused, or None when it is fine."""


@dataclass(frozen=True)
class Param:
    """One parameter: default, description and constraints.

    ``lo``/``hi`` become a FloatingPointRange (double) or IntegerRange (integer);
    ``positive`` refuses ``lo`` itself (ranges are inclusive); ``optional`` lets a double be
    NaN, meaning "not set" (only as the default: nobody can set NaN); ``choices`` restricts a
    string; ``check`` adds any other rule. ``type_`` is needed only when ``default`` is an
    empty list (then it is ``"string_array"`` or ``"double_array"``).
    """

    name: str
    default: Any
    description: str
    lo: float | None = None
    hi: float | None = None
    read_only: bool = False
    positive: bool = False
    optional: bool = False
    choices: tuple[str, ...] = ()
    check: Check | None = None
    type_: str | None = None


def _descriptor(p: Param):
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

    desc = ParameterDescriptor(description=p.description, read_only=p.read_only)
    if isinstance(p.default, bool):
        pass
    elif isinstance(p.default, int) and (p.lo is not None or p.hi is not None):
        desc.integer_range = [IntegerRange(
            from_value=int(p.lo if p.lo is not None else -(2**62)),
            to_value=int(p.hi if p.hi is not None else 2**62), step=0)]
    elif isinstance(p.default, float) and (p.lo is not None or p.hi is not None) \
            and not p.optional:  # rclpy's range check refuses the NaN default
        desc.floating_point_range = [FloatingPointRange(
            from_value=float(p.lo if p.lo is not None else -1e300),
            to_value=float(p.hi if p.hi is not None else 1e300), step=0.0)]
    desc.additional_constraints = "; ".join(_notes(p))
    return desc


def _notes(p: Param, read_only: str = "read-only: set at start-up (-p / --params-file)"
           ) -> list[str]:
    """The constraints a descriptor's ``additional_constraints`` states in words."""
    notes = []
    if p.positive:
        notes.append("must be > 0")
    if p.optional:
        notes.append("NaN (the default) means not set")
    if p.choices:
        notes.append("one of " + ", ".join(p.choices))
    if p.read_only:
        notes.append(read_only)
    return notes


def refusal(p: Param, value: Any) -> str | None:
    """Why ``value`` is refused for ``p`` (None if accepted). Ranges are checked here too,
    so the same reason text comes back for start-up values and ``ros2 param set``."""
    if isinstance(p.default, float) and not isinstance(value, bool):
        if not isinstance(value, (int, float)):
            return f"{p.name}: expected a number, got {value!r}"
        x = float(value)
        if math.isnan(x):
            return None if p.optional else f"{p.name}: must be a number, got NaN"
        if not math.isfinite(x):
            return f"{p.name}: must be finite, got {x}"
        if p.lo is not None and x < p.lo:
            return f"{p.name}: must be >= {p.lo:g}, got {x:g}"
        if p.hi is not None and x > p.hi:
            return f"{p.name}: must be <= {p.hi:g}, got {x:g}"
        if p.positive and x <= (p.lo or 0.0):
            return f"{p.name}: must be > {p.lo or 0.0:g}, got {x:g}"
    elif isinstance(p.default, int) and not isinstance(p.default, bool):
        if p.lo is not None and value < p.lo:
            return f"{p.name}: must be >= {p.lo}, got {value}"
        if p.hi is not None and value > p.hi:
            return f"{p.name}: must be <= {p.hi}, got {value}"
    if p.choices and value not in p.choices:
        return f"{p.name}: must be one of {', '.join(p.choices)}, got {value!r}"
    if p.check is not None:
        reason = p.check(value)
        return None if reason is None else f"{p.name}: {reason}"
    return None


def _coerce(p: Param, parameter):
    """An integer given for a double parameter becomes a double (a list likewise)."""
    from rclpy.parameter import Parameter

    if isinstance(p.default, float) and parameter.type_ == Parameter.Type.INTEGER:
        return Parameter(parameter.name, Parameter.Type.DOUBLE, float(parameter.value))
    if (p.type_ == "double_array" or (isinstance(p.default, list) and p.default
                                      and isinstance(p.default[0], float))) \
            and parameter.type_ == Parameter.Type.INTEGER_ARRAY:
        return Parameter(parameter.name, Parameter.Type.DOUBLE_ARRAY,
                         [float(v) for v in parameter.value])
    return parameter


def _say_wrong_type(node, q) -> None:
    """rclpy refuses a value of the wrong type before any callback, with a reason that does
    not name the parameter (``Wrong parameter type, expected 'Type.DOUBLE' ...``); log one
    line that does."""
    from rclpy.parameter import Parameter

    if q.type_ == Parameter.Type.NOT_SET or not node.has_parameter(q.name):
        return
    have = node.get_parameter(q.name).type_
    if have not in (Parameter.Type.NOT_SET, q.type_):
        node.get_logger().warning(
            f"parameter {q.name}: refused {q.value!r} of type {q.type_.name.lower()}; it "
            f"takes type {have.name.lower()}")


def declare(node, specs: Iterable[Param],
            on_change: Callable[[str, Any], None] | None = None) -> dict[str, Any]:
    """Declare ``specs`` on ``node`` and return their start-up values by name.

    Raises :class:`ParameterError` for a start-up value that is refused.
    """
    from rcl_interfaces.msg import SetParametersResult
    from rclpy.exceptions import (
        InvalidParameterTypeException,
        InvalidParameterValueException,
        ParameterUninitializedException,
    )
    from rclpy.parameter import Parameter

    specs = list(specs)
    by_name = {p.name: p for p in specs}
    # One pre-set callback per node: rclpy concatenates the lists every pre-set callback
    # returns, so a second one would duplicate each parameter being set.
    registry = getattr(node, "_apf_param_specs", None)
    if registry is None:
        registry = {}
        node._apf_param_specs = registry

        def pre_set(parameters):
            out = [_coerce(registry[q.name], q) if q.name in registry else q
                   for q in parameters]
            for q in out:
                _say_wrong_type(node, q)
            return out

        node.add_pre_set_parameters_callback(pre_set)
    registry.update(by_name)

    def on_set(parameters):
        for q in parameters:
            p = by_name.get(q.name)
            if p is None or q.type_ == Parameter.Type.NOT_SET:
                continue
            reason = refusal(p, q.value)
            if reason is not None:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def post_set(parameters):
        if on_change is None:
            return
        for q in parameters:
            if q.name in by_name:
                on_change(q.name, q.value)

    node.add_on_set_parameters_callback(on_set)
    values: dict[str, Any] = {}
    # Start-up values (command line, --params-file, constructor overrides) are read by
    # declare_parameters from this dict; coerce them the way pre_set does for later sets.
    overrides = getattr(node, "_parameter_overrides", None)
    for p in specs:
        if isinstance(overrides, dict) and p.name in overrides:
            overrides[p.name] = _coerce(p, overrides[p.name])
        try:
            if isinstance(p.default, list) and not p.default:
                kind = (Parameter.Type.DOUBLE_ARRAY if p.type_ == "double_array"
                        else Parameter.Type.STRING_ARRAY)
                node.declare_parameter(p.name, kind, _descriptor(p))
            else:
                node.declare_parameter(p.name, p.default, _descriptor(p))
        except InvalidParameterValueException as exc:  # rclpy's range check: our words
            given = overrides.get(p.name) if isinstance(overrides, dict) else None
            reason = refusal(p, given.value) if given is not None else None
            raise ParameterError(f"{node.get_fully_qualified_name()}: "
                                 f"{reason or f'parameter {exc}'}") from None
        except InvalidParameterTypeException as exc:  # e.g. -p v_max:=fast
            raise ParameterError(f"{node.get_fully_qualified_name()}: parameter {p.name}: "
                                 f"wrong type ({exc})") from None
        except TypeError as exc:
            raise ParameterError(f"{node.get_fully_qualified_name()}: parameter {p.name}: "
                                 f"{exc}") from None
        try:
            value = node.get_parameter(p.name).value
        except ParameterUninitializedException:
            value = []
        reason = refusal(p, value)
        if reason is not None:  # a range rclpy enforced differently, or an ignored callback
            raise ParameterError(f"{node.get_fully_qualified_name()}: {reason}")
        values[p.name] = list(value) if isinstance(value, (list, tuple, array.array)) else value
    if on_change is not None:
        node.add_post_set_parameters_callback(post_set)
    return values


def parameter_help(specs: Iterable[Param]) -> str:
    """One line per parameter for ``-h``: name, default, description, constraints."""
    lines = []
    for p in specs:
        span = [] if p.lo is None and p.hi is None else [
            f"{'-inf' if p.lo is None else f'{p.lo:g}'}.."
            f"{'inf' if p.hi is None else f'{p.hi:g}'}"]
        notes = "; ".join(span + _notes(p, read_only="read-only"))
        default = (str(p.default).lower() if isinstance(p.default, bool) else "[]"
                   if isinstance(p.default, list) and not p.default else repr(p.default))
        lines.append(f"  {p.name} (default {default}): {p.description}"
                     + (f" [{notes}]" if notes else ""))
    return "\n".join(lines)


def ros_name(value: Any) -> str | None:
    """Check for a robot / topic-base name: ``[A-Za-z][A-Za-z0-9_]*``."""
    import re

    if isinstance(value, str) and re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*", value):
        return None
    return f"must be a ROS name ([A-Za-z][A-Za-z0-9_]*), got {value!r}"


def names_check(value: Any) -> str | None:
    bad = [v for v in value if ros_name(v) is not None]
    if bad:
        return f"robot names must be ROS names, got {bad!r}"
    if len(set(value)) != len(list(value)):
        return f"robot names must be unique, got {list(value)!r}"
    return None


DEFAULT_SCENARIO = "case2.yaml"


def default_scenario_path() -> str:
    """``share/apf_multi/config/case2.yaml`` of the installed package (ament index), else
    the source tree's ``config/case2.yaml``."""
    from pathlib import Path

    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
        try:
            path = Path(get_package_share_directory("apf_multi")) / "config" / DEFAULT_SCENARIO
            if path.is_file():
                return str(path)
        except PackageNotFoundError:
            pass
    except ImportError:
        pass
    return str(Path(__file__).resolve().parents[2] / "config" / DEFAULT_SCENARIO)


def load_scenario_param(path: str, default: bool = False):
    """The scenario of a ``scenario`` parameter: None for '' (unless ``default``, then the
    package's case 2). Raises ScenarioError (a UsageError) naming the file and field."""
    from apf_multi.core.scenario import load_scenario

    if not path:
        if not default:
            return None
        path = default_scenario_path()
    return load_scenario(path)


def fleet_and_scenario(node: Any, head: dict[str, Any], fleet: Any = None,
                       scenario: Any = None) -> tuple[Any, Any]:
    """``(fleet, scenario)`` a node runs with: the ones given (already loaded, e.g. by the
    bring-up), else read from its ``fleet`` or ``scenario`` parameter (``head``: their
    values). One or the other: a fleet file is a scenario, which is then the fleet's."""
    if fleet is None and head["fleet"]:
        if head["scenario"] or scenario is not None:
            raise ParameterError(f"{node.get_fully_qualified_name()}: give fleet or "
                                 "scenario, not both (a fleet file is a scenario)")
        from apf_multi.fleet.fleetfile import load_fleet

        fleet = load_fleet(head["fleet"])
    if fleet is not None:
        return fleet, fleet.scenario
    return None, scenario if scenario is not None else load_scenario_param(head["scenario"])
