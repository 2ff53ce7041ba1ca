"""The names the ROS graph, the recorder and the analysis agree on, in one place: message
types, topics, the supervisor status keys, the bags' custom_data keys and MCAP constants."""

from __future__ import annotations

# -- message types (pkg/msg/Type, as rosbag2 and MCAP schemas name them) ---------------------
ODOMETRY = "nav_msgs/msg/Odometry"
TWIST = "geometry_msgs/msg/Twist"
TWIST_STAMPED = "geometry_msgs/msg/TwistStamped"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
POSE_ARRAY = "geometry_msgs/msg/PoseArray"
POSE_WITH_COVARIANCE = "geometry_msgs/msg/PoseWithCovarianceStamped"
MARKER_ARRAY = "visualization_msgs/msg/MarkerArray"
CLOCK = "rosgraph_msgs/msg/Clock"
LASER_SCAN = "sensor_msgs/msg/LaserScan"
DIAGNOSTIC_ARRAY = "diagnostic_msgs/msg/DiagnosticArray"
COMMAND_TYPES = (TWIST, TWIST_STAMPED)

# -- topics ------------------------------------------------------------------------------------
CLOCK_TOPIC = "/clock"
OBSTACLES_TOPIC = "/obstacles"
ROBOT_POSES_TOPIC = "/robot_poses"
STATUS_TOPIC = "/supervisor/status"
ODOM_FRAME = "odom"
LATCHED_TOPICS = frozenset({OBSTACLES_TOPIC})


def odom_topic(robot: str) -> str:
    return f"/{robot}/odom"


def cmd_vel_topic(robot: str) -> str:
    """What the base obeys (after the supervisor, for the master)."""
    return f"/{robot}/cmd_vel"


def cmd_vel_nav_topic(robot: str) -> str:
    """The planner's command before the supervisor (Nav2's ``cmd_vel_nav``)."""
    return f"/{robot}/cmd_vel_nav"


def goal_topic(robot: str) -> str:
    return f"/{robot}/goal_pose"


def scan_topic(robot: str) -> str:
    return f"/{robot}/scan"


def base_frame(robot: str) -> str:
    """``child_frame_id`` of a robot's odometry (namespace-prefixed, as diff_drive does)."""
    return f"{robot}/base_link"


def robot_of_odom_topic(topic: str) -> str | None:
    """``NAME`` of ``/NAME/odom`` (one namespace level), else None."""
    parts = topic.split("/")
    if len(parts) == 3 and parts[0] == "" and parts[2] == "odom" and parts[1]:
        return parts[1]
    return None


# ROS 2 topic names are limited (rmw's RMW_TOPIC_MAX_NAME_LENGTH, 255 - 8 for the DDS
# prefix); the longest topic a robot gets is /NAME/cmd_vel_nav, which bounds its name.
TOPIC_MAX_LENGTH = 247
LONGEST_ROBOT_TOPIC = cmd_vel_nav_topic("")
MAX_ROBOT_NAME_LENGTH = TOPIC_MAX_LENGTH - len(LONGEST_ROBOT_TOPIC)

# -- the supervisor's status (diagnostic_msgs/DiagnosticArray, one DiagnosticStatus) ----------
STATUS_NAME = "apf_multi: supervisor"
STATUS_KEYS = ("master", "enabled", "boosting", "boosts", "done", "stuck", "reached",
               "no_progress")

# -- bags ----------------------------------------------------------------------------------------
SCENARIO_KEY = "apf_multi.scenario"  # the scenario YAML text
SUPERVISOR_KEY = "apf_multi.supervisor"  # "true" / "false": the run's supervisor setting
SCENARIO_NAME_KEY = "apf_multi.scenario_name"  # the name when the YAML has none
REPAIRED_KEY = "apf_multi.repaired"  # set by `bag repair`: why and where the recording ends
CUSTOM_KEYS = (SCENARIO_KEY, SUPERVISOR_KEY, SCENARIO_NAME_KEY, REPAIRED_KEY)
MCAP_METADATA_NAME = "apf_multi"  # MCAP metadata record with the custom_data keys
ROSBAG2_METADATA_NAME = "rosbag2"  # MCAP metadata record rosbag2 writes at close
MCAP_MAGIC = b"\x89MCAP0\r\n"
SQLITE_MAGIC = b"SQLite format 3\x00"
