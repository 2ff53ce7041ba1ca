# Three ros2_control robots with Jazzy's diff_drive_controller defaults: each controller
# (node /NAME/diff_drive_controller) takes TwistStamped on ~/cmd_vel, drops commands older
# than cmd_vel_timeout (0.5 s), and publishes ~/odom in frame NAME/odom, child NAME/base_link
# (tf_frame_prefix_enable: true prefixes the frames with the controller's namespace).
# Each base's odometry starts at (0, 0, 0) of its own odom frame; `odom_origin` is where that
# frame sits in `map` (where the robot was put down): without it, wheel odometry of
# independent robots has no shared frame.
# No gains: the scale-free defaults of a 0.3 m, 0.5 m/s robot (apf_multi.core.scale).
name: diff_drive
fleet:
  frame: map
  pose_source: odom
  command: stamped
  topics:
    odom: /{name}/diff_drive_controller/odom
    cmd_vel: /{name}/diff_drive_controller/cmd_vel
  qos: {odom: reliable, cmd_vel: reliable}
  frames: {odom: "{name}/odom", base: "{name}/base_link"}
robots:   # radius m, v_max m/s; odom_origin [x, y, yaw] in map; goal [x, y] in map
  - {name: robot1, master: true, radius: 0.3, v_max: 0.5, odom_origin: [0.0, 0.0, 0.0],
     goal: [6.0, 0.0]}
  - {name: robot2, radius: 0.3, v_max: 0.5, odom_origin: [3.0, 3.0, -1.5707963267948966],
     goal: [3.0, -3.0]}
  - {name: robot3, radius: 0.3, v_max: 0.5, odom_origin: [6.0, 2.5, 3.141592653589793],
     goal: [0.5, 2.5]}
obstacles:
  - circle: {center: [1.5, -1.5], radius: 0.4}
supervisor:
  enabled: true
  strategy: paper
