"""QoS from fleet-file names, and incompatible-QoS events reported by topic and policy."""

from __future__ import annotations

import pytest

from apf_multi.fleet.health import Level
from apf_multi.nodes.qos import QosError, QosSpec, parse_qos, profile

pytestmark = pytest.mark.ros


@pytest.mark.parametrize(("value", "want"), [
    ("reliable", QosSpec("reliable", 10, "volatile")),
    ("best_effort", QosSpec("best_effort", 10, "volatile")),
    ("sensor_data", QosSpec("best_effort", 5, "volatile")),
    ({"reliability": "best_effort", "depth": 1}, QosSpec("best_effort", 1, "volatile")),
    ({"durability": "transient_local"}, QosSpec("reliable", 10, "transient_local")),
])
def test_names_and_mappings_give_the_profile(value, want) -> None:
    assert parse_qos(value) == want
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    p = profile(value)
    assert p.depth == want.depth
    assert p.reliability == {"reliable": ReliabilityPolicy.RELIABLE,
                             "best_effort": ReliabilityPolicy.BEST_EFFORT}[want.reliability]
    assert p.durability == {"volatile": DurabilityPolicy.VOLATILE,
                            "transient_local": DurabilityPolicy.TRANSIENT_LOCAL}[want.durability]


@pytest.mark.parametrize(("value", "field"), [
    ("reliabel", "fleet.qos.odom: unknown QoS 'reliabel'"),
    ({"reliability": "sometimes"}, "fleet.qos.odom.reliability"),
    ({"depth": 0}, "fleet.qos.odom.depth"),
    ({"depth": True}, "fleet.qos.odom.depth"),
    ({"history": "keep_all"}, "unknown QoS key(s) history"),
    (3, "expected a QoS name or mapping"),
])
def test_bad_entries_name_the_field(value, field) -> None:
    with pytest.raises(QosError, match=None) as info:
        parse_qos(value, "fleet.qos.odom")
    assert field in str(info.value)
    assert "\n" not in str(info.value)


def test_best_effort_publisher_into_reliable_subscription_is_reported(ros) -> None:
    """Both sides of a reliability mismatch report it, naming topic and policy (and the
    subscription side names the publisher's node and its offer); the health is ERROR; once
    the incompatible publisher is gone the health is OK again."""
    from std_msgs.msg import String

    from apf_multi.nodes.qos import QosWatch

    node = ros.node("qos_sub")
    watch = QosWatch(node)
    got: list[str] = []
    watch.create_subscription(String, "/qos_test/odom", lambda m: got.append(m.data),
                              "reliable")
    other = ros.node("qos_pub")
    pub_watch = QosWatch(other)
    pub = pub_watch.create_publisher(String, "/qos_test/odom", "best_effort")
    assert ros.wait(lambda: watch.events and pub_watch.events, timeout=5), \
        (watch.events, pub_watch.events)
    event = watch.events[0]
    assert (event.topic, event.side, event.policy) == ("/qos_test/odom", "subscription",
                                                       "RELIABILITY")
    assert "/qos_pub: best_effort" in event.peers, event.peers
    assert pub_watch.events[0].side == "publisher"
    assert pub_watch.events[0].policy == "RELIABILITY"
    health = watch.health()
    assert health.level == Level.ERROR
    assert "/qos_test/odom" in health.message and "RELIABILITY" in health.message
    pub.publish(String(data="lost"))
    ros.spin_for(0.3)
    assert got == []  # really incompatible: nothing arrives
    other.destroy_publisher(pub)
    assert ros.wait(lambda: watch.health().level == Level.OK, timeout=5), watch.health()


def test_compatible_endpoints_report_nothing(ros) -> None:
    from std_msgs.msg import String

    from apf_multi.nodes.qos import QosWatch

    node = ros.node("qos_ok")
    watch = QosWatch(node)
    got: list[str] = []
    watch.create_subscription(String, "/qos_ok/odom", lambda m: got.append(m.data),
                              "best_effort")
    pub = watch.create_publisher(String, "/qos_ok/odom", "reliable")
    assert ros.wait(lambda: pub.get_subscription_count() > 0, timeout=5)
    assert ros.wait(lambda: (pub.publish(String(data="x")), bool(got))[1], timeout=5)
    assert watch.events == [] and watch.health().level == Level.OK


def test_transient_local_subscription_against_volatile_publisher(ros) -> None:
    from std_msgs.msg import String

    from apf_multi.nodes.qos import QosWatch

    node = ros.node("qos_dur")
    watch = QosWatch(node)
    watch.create_subscription(String, "/qos_dur/x", lambda m: None,
                              {"durability": "transient_local"})
    ros.node("qos_dur_pub").create_publisher(String, "/qos_dur/x", profile("reliable"))
    assert ros.wait(lambda: watch.events, timeout=5)
    assert watch.events[0].policy == "DURABILITY"
    assert "DURABILITY" in watch.health().message


def test_a_peer_that_keeps_coming_back_is_said_each_time_and_kept_bounded() -> None:
    """Every incompatible-QoS event is logged; the watch keeps the latest MAX_EVENTS of
    them (not one per event for as long as the node runs) and the current one per topic."""
    from types import SimpleNamespace

    from rclpy.qos import QoSPolicyKind

    from apf_multi.nodes.qos import MAX_EVENTS, QosWatch

    said: list[str] = []
    node = SimpleNamespace(
        get_fully_qualified_name=lambda: "/fake", resolve_topic_name=lambda t: t,
        get_publishers_info_by_topic=lambda t: [],
        get_logger=lambda: SimpleNamespace(warning=said.append))
    watch = QosWatch(node)
    callbacks = watch.subscription_callbacks("/fake/odom")
    for k in range(1, 3 * MAX_EVENTS + 1):
        callbacks.incompatible_qos(SimpleNamespace(
            last_policy_kind=QoSPolicyKind.RELIABILITY, total_count=k))
    assert len(said) == 3 * MAX_EVENTS and "RELIABILITY" in said[-1]
    assert [e.total for e in watch.events] == list(range(2 * MAX_EVENTS + 1, 3 * MAX_EVENTS + 1))
    assert list(watch.latest.values())[0].total == 3 * MAX_EVENTS
