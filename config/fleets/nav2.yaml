# Three Nav2-style robots: each namespaced /NAME with Nav2's names: odometry on /NAME/odom,
# Twist on /NAME/cmd_vel (what Nav2's controller_server publishes and bases take), and
# AMCL's pose estimate /NAME/amcl_pose (geometry_msgs/PoseWithCovarianceStamped in `map`).
# Poses come from localization (already in the shared frame `map`); odometry gives speeds.
# Namespaced Nav2 robots remap /tf to tf, so their frames keep Nav2's plain names.
# `start` is where each robot is at the beginning (for a headless or simulated run).
name: nav2
fleet:
  frame: map
  pose_source: localization
  command: twist
  topics:
    odom: /{name}/odom
    cmd_vel: /{name}/cmd_vel
    pose: /{name}/amcl_pose
  qos: {odom: reliable, pose: reliable, cmd_vel: reliable}
  frames: {odom: odom, base: base_link}
robots:   # radius m, v_max m/s; start [x, y, yaw] and goal [x, y] in map
  - {name: robot1, master: true, radius: 0.3, v_max: 0.5, start: [0.0, 0.0, 0.0],
     goal: [6.0, 0.0]}
  - {name: robot2, radius: 0.3, v_max: 0.5, start: [3.0, 3.0, -1.5707963267948966],
     goal: [3.0, -3.0]}
  - {name: robot3, radius: 0.3, v_max: 0.5, start: [6.0, 2.5, 3.141592653589793],
     goal: [0.5, 2.5]}
obstacles:
  - circle: {center: [1.5, -1.5], radius: 0.4}
supervisor:
  enabled: true
  strategy: paper
