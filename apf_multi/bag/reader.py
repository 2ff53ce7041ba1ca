"""Reading bags, in three layers (rosbags' shape):

* :mod:`apf_multi.bag.sources` - storage: which files, their topics and metadata, raw CDR
  batches (the MCAP fast path and the generic rosbags path behind one protocol);
* :mod:`apf_multi.bag.decode` - raw batches -> per-topic arrays with the wire layer's
  numpy decoders;
* :mod:`apf_multi.bag.run` - the run rebuilt from those arrays (trace, obstacles, goals,
  supervisor, boosts, provenance).

This module re-exports the names callers use.
"""

from __future__ import annotations

from apf_multi.bag.decode import TopicArrays, read_topics
from apf_multi.bag.run import RecordedRun, read_run, summarize_run
from apf_multi.bag.sources import Batch, McapSource, RosbagsSource, Source, TopicInfo, open_bag

BagSource = open_bag

__all__ = ["BagSource", "Batch", "McapSource", "RecordedRun", "RosbagsSource", "Source",
           "TopicArrays", "TopicInfo", "open_bag", "read_run", "read_topics", "summarize_run"]
