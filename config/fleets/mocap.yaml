# Three robots under a motion-capture system: one geometry_msgs/PoseArray on /robot_poses
# in `map` with every robot's pose in `robots` order (as a tracker's bridge publishes it,
# best effort), odometry on /NAME/odom for speeds, Twist on /NAME/cmd_vel.
name: mocap
fleet:
  frame: map
  pose_source: mocap
  command: twist
  topics:
    odom: /{name}/odom
    cmd_vel: /{name}/cmd_vel
    poses: /robot_poses
  qos: {odom: reliable, poses: best_effort, cmd_vel: reliable}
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
