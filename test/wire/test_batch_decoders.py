"""apf_multi.wire: the batch (numpy) decoders against rosbags' deserializer, every string
alignment, big-endian CDR, and the refusal of anything that is not plain CDR."""

from __future__ import annotations

from itertools import product

import numpy as np
import pytest

from apf_multi.wire import odometry, twist
from apf_multi.wire.names import ODOMETRY, TWIST, TWIST_STAMPED


@pytest.fixture(scope="module")
def store():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def _fields(batch, names: str) -> dict:
    return {k: getattr(batch, k) for k in names.split()}


def decode_odometry(buf, starts, lengths):
    return _fields(odometry.decode_batch(buf, starts, lengths),
                   "stamp_ns position orientation linear angular ok")


def decode_twist(buf, starts, lengths, stamped):
    return _fields(twist.decode_batch(buf, starts, lengths, stamped),
                   "stamp_ns linear angular ok")


def _odom(store, frame: str, child: str, values: np.ndarray, sec: int, nsec: int):
    t = store.types
    vec = t["geometry_msgs/msg/Vector3"]
    return t["nav_msgs/msg/Odometry"](
        header=t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](
            sec=sec, nanosec=nsec), frame_id=frame),
        child_frame_id=child,
        pose=t["geometry_msgs/msg/PoseWithCovariance"](
            pose=t["geometry_msgs/msg/Pose"](
                position=t["geometry_msgs/msg/Point"](x=values[0], y=values[1], z=values[2]),
                orientation=t["geometry_msgs/msg/Quaternion"](
                    x=values[3], y=values[4], z=values[5], w=values[6])),
            covariance=np.arange(36, dtype=float)),
        twist=t["geometry_msgs/msg/TwistWithCovariance"](
            twist=t["geometry_msgs/msg/Twist"](
                linear=vec(x=values[7], y=values[8], z=values[9]),
                angular=vec(x=values[10], y=values[11], z=values[12])),
            covariance=-np.arange(36, dtype=float)))


def _pack(raws: list[bytes], pad: int = 3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Messages at odd offsets of one buffer (as inside an MCAP chunk)."""
    buf, starts = b"", []
    for raw in raws:
        buf += b"\xee" * pad
        starts.append(len(buf))
        buf += raw
    return (np.frombuffer(buf, np.uint8), np.array(starts), np.array([len(r) for r in raws]))


def test_decode_odometry_matches_rosbags_for_every_string_alignment(store):
    rng = np.random.default_rng(1)
    raws, expected = [], []
    # frame_id / child_frame_id lengths 0..8: every alignment of the second string and of
    # the float64 block relative to the CDR body
    for n1, n2 in product(range(9), range(9)):
        values = rng.normal(size=13)
        sec, nsec = int(rng.integers(0, 2**31 - 1)), int(rng.integers(0, 10**9))
        msg = _odom(store, "f" * n1, "c" * n2, values, sec, nsec)
        raws.append(bytes(store.serialize_cdr(msg, ODOMETRY)))
        expected.append((sec * 10**9 + nsec, values))
    buf, starts, lengths = _pack(raws)
    dec = decode_odometry(buf, starts, lengths)
    assert dec["ok"].all()
    for i, (stamp, values) in enumerate(expected):
        back = store.deserialize_cdr(raws[i], ODOMETRY)
        assert dec["stamp_ns"][i] == stamp
        p, tw = back.pose.pose, back.twist.twist
        assert dec["position"][i].tolist() == [p.position.x, p.position.y, p.position.z]
        assert dec["orientation"][i].tolist() == [p.orientation.x, p.orientation.y,
                                                  p.orientation.z, p.orientation.w]
        assert dec["linear"][i].tolist() == [tw.linear.x, tw.linear.y, tw.linear.z]
        assert dec["angular"][i].tolist() == [tw.angular.x, tw.angular.y, tw.angular.z]
        assert dec["position"][i].tolist() == values[:3].tolist()
        assert dec["angular"][i, 2] == values[12]


def test_decode_odometry_negative_seconds_and_refusals(store):
    values = np.arange(13, dtype=float)
    good = bytes(store.serialize_cdr(_odom(store, "odom", "r/base_link", values, -3, 5),
                                     ODOMETRY))
    big = bytes(store.serialize_cdr(_odom(store, "odom", "r/base_link", values, 1, 2),
                                    ODOMETRY, little_endian=False))
    truncated = good[:200]
    bad_len = bytearray(good)
    bad_len[12:16] = (10**6).to_bytes(4, "little")  # frame_id longer than the message
    buf, starts, lengths = _pack([good, big, truncated, bytes(bad_len), good[:3]])
    pl_cdr = b"\x00\x03" + good[2:]  # PL_CDR_LE: fields elsewhere, never decoded as CDR
    xcdr2 = b"\x00\x07" + good[2:]
    buf, starts, lengths = _pack([good, big, truncated, bytes(bad_len), good[:3], pl_cdr,
                                  xcdr2])
    dec = decode_odometry(buf, starts, lengths)
    assert dec["ok"].tolist() == [True, True, False, False, False, False, False]
    assert dec["stamp_ns"][0] == -3 * 10**9 + 5
    assert dec["stamp_ns"][1] == 1 * 10**9 + 2  # big-endian CDR decoded with its byte order
    assert dec["linear"][0].tolist() == [7.0, 8.0, 9.0] == dec["linear"][1].tolist()
    assert dec["position"][1].tolist() == [0.0, 1.0, 2.0]


def test_scalar_decoders_refuse_other_representations_by_name(store):
    from apf_multi.wire.checks import BadMessage

    values = np.arange(13, dtype=float) / 10
    good = bytes(store.serialize_cdr(_odom(store, "odom", "r/base_link", values, 1, 2),
                                     ODOMETRY))
    big = bytes(store.serialize_cdr(_odom(store, "odom", "r/base_link", values, 1, 2),
                                    ODOMETRY, little_endian=False))
    assert odometry.decode(big) == odometry.decode(good)
    for head, name in ((b"\x00\x03", "PL_CDR_LE"), (b"\x00\x07", "CDR2_LE"),
                       (b"\x00\x11", "CDR2_LE"), (b"\x12\x34", "unknown 0x1234")):
        with pytest.raises(BadMessage, match=f"encapsulation {name} is not plain CDR"):
            odometry.decode(head + good[2:])
    plain = bytes(store.serialize_cdr(store.types[TWIST](
        linear=store.types["geometry_msgs/msg/Vector3"](x=1.5, y=0.0, z=0.0),
        angular=store.types["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=-2.0)), TWIST))
    assert twist.decode(plain, False) == (1.5, -2.0, None)
    with pytest.raises(BadMessage, match="PL_CDR_BE"):
        twist.decode(b"\x00\x02" + plain[2:], False)


def test_decode_twist_and_twist_stamped(store):
    t = store.types
    vec = t["geometry_msgs/msg/Vector3"]
    raws_plain, raws_stamped = [], []
    for k in range(6):
        tw = t["geometry_msgs/msg/Twist"](linear=vec(x=k + 0.5, y=1.0, z=2.0),
                                          angular=vec(x=3.0, y=4.0, z=-k - 0.25))
        raws_plain.append(bytes(store.serialize_cdr(tw, TWIST)))
        st = t["geometry_msgs/msg/TwistStamped"](
            header=t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](
                sec=k, nanosec=7), frame_id="x" * k), twist=tw)
        raws_stamped.append(bytes(store.serialize_cdr(st, TWIST_STAMPED)))
    for raws, stamped in ((raws_plain, False), (raws_stamped, True)):
        dec = decode_twist(*_pack(raws), stamped)
        assert dec["ok"].all()
        assert dec["linear"][:, 0].tolist() == [k + 0.5 for k in range(6)]
        assert dec["angular"][:, 2].tolist() == [-k - 0.25 for k in range(6)]
        if stamped:
            assert dec["stamp_ns"].tolist() == [k * 10**9 + 7 for k in range(6)]




def test_scalar_paths_agree_with_rosbags_on_the_header(store):
    """std_msgs/Header (stamp: sec, nanosec; frame_id) in every message family that has
    one: what rosbags writes (both byte orders, every frame_id length mod 4, negative sec)
    the scalar decoders read, and what the encoders write rosbags reads."""
    from apf_multi.wire import poses, status

    t = store.types
    pose = t["geometry_msgs/msg/Pose"](
        position=t["geometry_msgs/msg/Point"](x=1.0, y=2.0, z=0.0),
        orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))
    vec = t["geometry_msgs/msg/Vector3"](x=0.5, y=0.0, z=0.0)
    diag = t["diagnostic_msgs/msg/DiagnosticStatus"](
        level=0, name="s", message="m", hardware_id="h",
        values=[t["diagnostic_msgs/msg/KeyValue"](key="k", value="v")])
    values = status.status_values(master="r1", enabled=True, boosting=False, boosts=0,
                                  done=False)
    still = np.zeros(13)
    still[6] = 1.0  # orientation w

    def cdr(msgtype: str, little: bool, **fields) -> bytes:
        return bytes(store.serialize_cdr(t[msgtype](**fields), msgtype, little_endian=little))

    for (sec, nsec), frame, little in product(((0, 0), (1, 2), (-3, 999_999_999),
                                               (2**31 - 1, 5)),
                                              ("", "o", "od", "odo", "odom"), (True, False)):
        ns = sec * 10**9 + nsec
        header = t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](
            sec=sec, nanosec=nsec), frame_id=frame)
        odom = odometry.decode(bytes(store.serialize_cdr(
            _odom(store, frame, "c", still, sec, nsec), ODOMETRY, little_endian=little)))
        assert (odom.stamp_ns, odom.frame_id) == (ns, frame)
        assert twist.decode(cdr(TWIST_STAMPED, little, header=header,
                                twist=t[TWIST](linear=vec, angular=vec)), True)[2] == ns
        assert poses.decode_pose_stamped(cdr("geometry_msgs/msg/PoseStamped", little,
                                             header=header, pose=pose))[:2] == (ns, frame)
        assert poses.decode_pose_array(cdr("geometry_msgs/msg/PoseArray", little,
                                           header=header, poses=[pose]))[:2] == (ns, frame)
        assert status.decode_status(cdr("diagnostic_msgs/msg/DiagnosticArray", little,
                                        header=header, status=[diag]))[0].stamp_ns == ns
        if not little:
            continue
        for raw, msgtype in (
                (odometry.OdometryEncoder(frame, "c").encode(ns, 1, 2, 0, 1, 0, 0), ODOMETRY),
                (twist.CommandEncoder(True, frame).encode(0.1, 0.2, ns), TWIST_STAMPED),
                (poses.encode_pose_stamped(ns, 1, 2, 0, frame),
                 "geometry_msgs/msg/PoseStamped"),
                (poses.encode_pose_array(np.zeros((1, 3)), ns, frame),
                 "geometry_msgs/msg/PoseArray"),
                (status.encode_status(ns, values, frame),
                 "diagnostic_msgs/msg/DiagnosticArray")):
            back = store.deserialize_cdr(raw, msgtype).header
            assert (back.stamp.sec, back.stamp.nanosec, back.frame_id) == (sec, nsec, frame)
