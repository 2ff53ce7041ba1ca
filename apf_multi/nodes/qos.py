"""QoS profiles from the names a fleet file uses, and incompatible-QoS events reported, never
silent.

Profiles: :func:`parse_qos` reads a fleet file's QoS entry, either a name (``reliable``,
``best_effort``, ``sensor_data`` = best effort, depth 5, as rclpy's ``qos_profile_sensor_data``;
``system_default`` = the middleware's defaults, what ros2_control's controllers use) or a
mapping ``{reliability: reliable|best_effort, depth: N, durability: volatile|transient_local}``,
into a :class:`QosSpec` (pure, checked, one-line :class:`QosError` naming the field);
:func:`profile` makes the rclpy ``QoSProfile``.

Reporting: DDS does not match a reliable subscription with a best-effort publisher (nor a
transient-local subscription with a volatile publisher): no message ever arrives and rclpy
only prints a generic warning. :class:`QosWatch` gives every subscription and publisher a node
creates through it event callbacks for ``incompatible_qos`` (rclpy's
``SubscriptionEventCallbacks`` / ``PublisherEventCallbacks``) that log one warning per topic and
peer count naming the topic, the policy and, for a subscription, the publishers' offered
reliability/durability, and keep each event as :class:`QosEvent` for ``/diagnostics``
(:meth:`QosWatch.health`: ERROR while any topic has an incompatible peer).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from apf_multi.errors import UsageError
from apf_multi.fleet.health import HealthStatus, Level

RELIABILITIES = ("reliable", "best_effort", "system_default")
DURABILITIES = ("volatile", "transient_local", "system_default")
NAMED = {
    "reliable": ("reliable", 10, "volatile"),
    "best_effort": ("best_effort", 10, "volatile"),
    "sensor_data": ("best_effort", 5, "volatile"),
    "system_default": ("system_default", 10, "system_default"),
}
MAX_DEPTH = 10_000
MAX_EVENTS = 100
"""Incompatible-QoS events a :class:`QosWatch` keeps (the latest; a peer that keeps coming
back raises one each time, for as long as the node runs)."""


class QosError(UsageError):
    """A QoS entry that names no profile or policy this module knows."""


@dataclass(frozen=True)
class QosSpec:
    """A QoS profile by names: reliability, history depth (keep last), durability."""

    reliability: str = "reliable"
    depth: int = 10
    durability: str = "volatile"

    def describe(self) -> str:
        return f"{self.reliability}, depth {self.depth}, {self.durability}"


def parse_qos(value: Any, what: str = "qos") -> QosSpec:
    """The :class:`QosSpec` of a fleet-file QoS entry (a name or a mapping); ``what`` names
    the field in the error. Accepts a :class:`QosSpec` as it is."""
    if isinstance(value, QosSpec):
        return value
    if isinstance(value, str):
        if value not in NAMED:
            raise QosError(f"{what}: unknown QoS {value!r} (one of {', '.join(NAMED)}, or a "
                           f"mapping with reliability, depth, durability)")
        return QosSpec(*NAMED[value])
    if isinstance(value, Mapping):
        unknown = set(value) - {"reliability", "depth", "durability"}
        if unknown:
            raise QosError(f"{what}: unknown QoS key(s) {', '.join(sorted(map(str, unknown)))} "
                           f"(reliability, depth, durability)")
        reliability = value.get("reliability", "reliable")
        durability = value.get("durability", "volatile")
        depth = value.get("depth", 10)
        if reliability not in RELIABILITIES:
            raise QosError(f"{what}.reliability: must be one of {', '.join(RELIABILITIES)}, "
                           f"got {reliability!r}")
        if durability not in DURABILITIES:
            raise QosError(f"{what}.durability: must be one of {', '.join(DURABILITIES)}, "
                           f"got {durability!r}")
        if isinstance(depth, bool) or not isinstance(depth, int) or not 1 <= depth <= MAX_DEPTH:
            raise QosError(f"{what}.depth: must be an integer in 1..{MAX_DEPTH}, got {depth!r}")
        return QosSpec(reliability, depth, durability)
    raise QosError(f"{what}: expected a QoS name or mapping, got {type(value).__name__}")


def profile(value: Any, what: str = "qos") -> Any:
    """The rclpy ``QoSProfile`` of a QoS entry (see :func:`parse_qos`)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    spec = parse_qos(value, what)
    reliability = {"reliable": ReliabilityPolicy.RELIABLE,
                   "best_effort": ReliabilityPolicy.BEST_EFFORT,
                   "system_default": ReliabilityPolicy.SYSTEM_DEFAULT}[spec.reliability]
    durability = {"volatile": DurabilityPolicy.VOLATILE,
                  "transient_local": DurabilityPolicy.TRANSIENT_LOCAL,
                  "system_default": DurabilityPolicy.SYSTEM_DEFAULT}[spec.durability]
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=spec.depth,
                      reliability=reliability, durability=durability)


# -- incompatible-QoS events ------------------------------------------------------------------


@dataclass(frozen=True)
class QosEvent:
    """One incompatible-QoS event: which side of which topic, the policy, the peers so far."""

    topic: str
    side: str  # "subscription" (a publisher offers too little) | "publisher"
    policy: str  # e.g. RELIABILITY, DURABILITY
    total: int  # incompatible peers seen so far on this endpoint
    peers: str  # the other side's QoS, as far as the graph tells
    wall_time: float

    def describe(self) -> str:
        if self.side == "subscription":
            head = (f"QoS incompatible on {self.topic}: this subscription requests more "
                    f"{self.policy} than {self.total} publisher(s) offer")
        else:
            head = (f"QoS incompatible on {self.topic}: this publisher offers less "
                    f"{self.policy} than {self.total} subscription(s) request")
        return head + (f" ({self.peers})" if self.peers else "") + ": no messages between them"


def _policy_name(kind: Any) -> str:
    from rclpy.event_handler import qos_policy_name_from_kind

    try:
        return str(qos_policy_name_from_kind(kind))
    except Exception:  # an rmw kind this rclpy has no name for
        return str(kind)


def _endpoint_qos(info: Any) -> str:
    """``node: reliability/durability`` of a graph endpoint (TopicEndpointInfo)."""
    q = info.qos_profile
    rel = getattr(q.reliability, "name", str(q.reliability)).lower()
    dur = getattr(q.durability, "name", str(q.durability)).lower()
    if info.node_name.startswith("_NODE_NAME_UNKNOWN"):  # its node not discovered yet
        return f"{rel}/{dur}"
    node = f"{info.node_namespace.rstrip('/')}/{info.node_name}"
    return f"{node}: {rel}/{dur}"


class QosWatch:
    """Incompatible-QoS reporting for the endpoints a node makes through it.

    ``create_subscription`` / ``create_publisher`` wrap the node's methods with the event
    callbacks; :attr:`events` keeps the latest :data:`MAX_EVENTS` events, :meth:`health`
    summarizes the current ones. A warning is logged for each event (one per new
    incompatible peer of an endpoint)."""

    def __init__(self, node: Any, status_name: str = "",
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.node = node
        self.status_name = status_name or f"{node.get_fully_qualified_name()}: qos"
        self.events: list[QosEvent] = []
        self.latest: dict[tuple[str, str], QosEvent] = {}
        self._own: dict[tuple[str, str], Any] = {}  # (resolved topic, side) -> our QoSProfile
        self._clock = clock

    # -- endpoints ------------------------------------------------------------------------

    def subscription_callbacks(self, topic: str) -> Any:
        from rclpy.event_handler import SubscriptionEventCallbacks

        return SubscriptionEventCallbacks(
            incompatible_qos=lambda info: self._on_event(topic, "subscription", info))

    def publisher_callbacks(self, topic: str) -> Any:
        from rclpy.event_handler import PublisherEventCallbacks

        return PublisherEventCallbacks(
            incompatible_qos=lambda info: self._on_event(topic, "publisher", info))

    def create_subscription(self, msg_type: Any, topic: str, callback: Callable[..., None],
                            qos: Any, **kwargs: Any) -> Any:
        """``node.create_subscription`` with the event callbacks (``qos`` a QoSProfile, a
        name or a mapping)."""
        qos = qos if _is_profile(qos) else profile(qos, topic)
        sub = self.node.create_subscription(msg_type, topic, callback, qos, **kwargs,
                                            event_callbacks=self.subscription_callbacks(topic))
        self._own[(sub.topic_name, "subscription")] = qos
        return sub

    def create_publisher(self, msg_type: Any, topic: str, qos: Any, **kwargs: Any) -> Any:
        qos = qos if _is_profile(qos) else profile(qos, topic)
        pub = self.node.create_publisher(msg_type, topic, qos, **kwargs,
                                         event_callbacks=self.publisher_callbacks(topic))
        self._own[(pub.topic_name, "publisher")] = qos
        return pub

    # -- events ---------------------------------------------------------------------------

    def _on_event(self, topic: str, side: str, info: Any) -> None:
        # the name the graph knows (remapped, namespaced) for the endpoint's topic
        resolved = self._resolve(topic)
        peers = ""
        try:
            found = (self.node.get_publishers_info_by_topic(resolved) if side == "subscription"
                     else self.node.get_subscriptions_info_by_topic(resolved))
            peers = "; ".join(_endpoint_qos(e) for e in found
                              if not self._is_self(e))
        except Exception:  # the graph may not have caught up: the event stands on its own
            peers = ""
        event = QosEvent(resolved, side, _policy_name(info.last_policy_kind),
                         int(info.total_count), peers, self._clock())
        self.events.append(event)
        del self.events[:-MAX_EVENTS]
        self.latest[(resolved, side)] = event
        self.node.get_logger().warning(event.describe())

    def _resolve(self, topic: str) -> str:
        try:
            return str(self.node.resolve_topic_name(topic))
        except Exception:
            return topic

    def _is_self(self, endpoint: Any) -> bool:
        return bool(endpoint.node_name == self.node.get_name()
                    and endpoint.node_namespace == self.node.get_namespace())

    def refresh(self) -> None:
        """Forget the events of endpoints whose incompatible peers have gone (checked for
        reliability and durability, the policies the graph shows; others stay)."""
        for key, event in list(self.latest.items()):
            own = self._own.get(key)
            if own is None or event.policy not in ("RELIABILITY", "DURABILITY"):
                continue
            topic, side = key
            try:
                found = (self.node.get_publishers_info_by_topic(topic) if side == "subscription"
                         else self.node.get_subscriptions_info_by_topic(topic))
            except Exception:
                continue
            if not any(_incompatible(own, e.qos_profile, side) for e in found
                       if not self._is_self(e)):
                del self.latest[key]
                self.node.get_logger().info(f"QoS on {topic}: no incompatible peer any more")

    def health(self) -> HealthStatus:
        """ERROR naming every topic with an incompatible peer, else OK."""
        self.refresh()
        if not self.latest:
            return HealthStatus(self.status_name, Level.OK, "no incompatible QoS")
        values = tuple((f"{side} {topic}", f"{e.policy} incompatible with {e.total} peer(s)"
                        + (f" ({e.peers})" if e.peers else ""))
                       for (topic, side), e in sorted(self.latest.items()))
        topics = ", ".join(sorted({topic for topic, _ in self.latest}))
        policies = ", ".join(sorted({e.policy for e in self.latest.values()}))
        return HealthStatus(self.status_name, Level.ERROR,
                      f"incompatible QoS ({policies}) on {topics}", values)


def _is_profile(qos: Any) -> bool:
    from rclpy.qos import QoSProfile

    return isinstance(qos, QoSProfile)


def _incompatible(own: Any, other: Any, side: str) -> bool:
    """Does ``other`` (a peer's QoSProfile) fail ``own`` on reliability or durability?"""
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    sub, pub = (own, other) if side == "subscription" else (other, own)
    return bool((sub.reliability == ReliabilityPolicy.RELIABLE
                 and pub.reliability == ReliabilityPolicy.BEST_EFFORT)
                or (sub.durability == DurabilityPolicy.TRANSIENT_LOCAL
                    and pub.durability == DurabilityPolicy.VOLATILE))
