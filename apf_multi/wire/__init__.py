"""The wire layer: every message this package sends, records or reads, as bytes, without ROS.

One module per message family, each holding its CDR layout once (named offsets) with the
scalar path (one message: nodes) and the numpy batch path (many messages: bags) built on it:

* :mod:`~apf_multi.wire.cdr` - encapsulation header (CDR_LE / CDR_BE only, anything else
  refused by name), alignment, strings, numpy gathers, the batch decoders' byte-order loop
  (:func:`~apf_multi.wire.cdr.decode_batches`) and the batch encoders' column writes;
* :mod:`~apf_multi.wire.odometry` - ``nav_msgs/Odometry``;
* :mod:`~apf_multi.wire.twist` - ``geometry_msgs/Twist`` and ``TwistStamped``;
* :mod:`~apf_multi.wire.poses` - ``PoseArray`` (``/robot_poses``), ``PoseStamped`` (goals),
  ``rosgraph_msgs/Clock``;
* :mod:`~apf_multi.wire.status` - the supervisor's ``DiagnosticArray`` status;
* :mod:`~apf_multi.wire.markers` - the ``/obstacles`` MarkerArray convention;
* :mod:`~apf_multi.wire.scan` - ``sensor_msgs/LaserScan`` checks;
* :mod:`~apf_multi.wire.checks` - :class:`BadMessage` and the value checks;
* :mod:`~apf_multi.wire.names` - type names, topic names, status keys, custom_data keys.

Nothing here imports rclpy or rosbags: :mod:`apf_multi.nodes.conversions` adapts rclpy
messages to it, :mod:`apf_multi.bag` reads and writes bags with it.
"""
