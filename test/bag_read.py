"""Shared by the bag tests (test/bag, test/nodes): a rosbag2 folder read back by readers
that are not this package's: rosbags, mcap + mcap-ros2-support, and its metadata.yaml."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml


def read_all(bag: Path) -> dict[str, list]:
    """Topic -> list of (log_time, decoded message) via rosbags' AnyReader."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    out: dict[str, list] = {}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for conn, t, raw in reader.messages():
            out.setdefault(conn.topic, []).append((t, reader.deserialize(raw, conn.msgtype)))
    return out


def rosbags_counts(bag: Path) -> dict[str, int]:
    """Messages per topic via rosbags' AnyReader, every one deserialized."""
    return {topic: len(messages) for topic, messages in read_all(bag).items()}


def mcap_counts(mcap: Path) -> dict[str, int]:
    """Messages per topic of one ``.mcap`` via mcap's reader and mcap-ros2-support's
    decoder, every one decoded."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    counts: dict[str, int] = {}
    with mcap.open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _, channel, _, decoded in reader.iter_decoded_messages():
            assert decoded is not None
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    return counts


def bag_info(bag: Path) -> dict[str, Any]:
    """``rosbag2_bagfile_information`` of the folder's metadata.yaml."""
    return yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]


def metadata_counts(bag: Path) -> dict[str, int]:
    """Topic -> message_count as metadata.yaml lists them (topics with none included); the
    bag's message_count must be their sum."""
    info = bag_info(bag)
    counts = {t["topic_metadata"]["name"]: t["message_count"]
              for t in info["topics_with_message_count"]}
    assert info["message_count"] == sum(counts.values())
    return counts


def topic_metadata(info: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Topic -> its topic_metadata in :func:`bag_info` (type, offered QoS, type hash)."""
    return {t["topic_metadata"]["name"]: t["topic_metadata"]
            for t in info["topics_with_message_count"]}
