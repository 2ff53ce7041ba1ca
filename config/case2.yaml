# The paper's case 2: robot 2 starts at (120, 20). Without the supervisor both robots are
# trapped; with the non-minimum speed algorithm on the master (robot 1) both arrive.
#
# Workspace (designed here; the paper's figure is not available). A "Λ"-shaped wall of two
# sloping arms separates the start area (below) from the goals (above, at (55, 50) and
# (65, 50)). Its only opening is a door at the apex, x = 56.75 .. 63.25, y = 35: 6.5 m wide.
# Why the outcomes hold:
# - The arms rise toward the door, so each robot's attraction, which points up through the
#   wall, slides it along its arm to the door (no single-robot trap on a face).
# - One robot fits through the door: in its centre the clearance to each post is 2.25 m and
#   the two posts' repulsions cancel sideways, leaving less than the attraction.
# - Two robots side by side do not: robot repulsion reaches 6 m (rho0_robot), so a robot
#   waiting beside the door pushes the other against the far post. Robot 1 needs about 33 s
#   to reach the door; from (120, 20) robot 2 needs about the same. They arrive together,
#   each closes the door to the other, and attraction, wall and robot repulsions cancel for
#   both: a local minimum of the joint field (in case 2 without the supervisor: stuck from
#   32.7 s and 35.9 s, both robots below 0.002 m/s from t = 50 s on; README's paper table has
#   the commands).
# - From (140, 20) (case 1) robot 2 arrives about 9 s after robot 1, which is already
#   through the door: both arrive.
# - With the supervisor the master never drops below v_min = 0.8 m/s while it is d_min or
#   farther from its goal (once it has reached v_min, 0.4 s after its start from rest;
#   README's paper table has the command); the field still steers it, so it circles at the
#   door mouth, the circle carries it into the door, it passes, and robot 2 follows (the
#   paper's fig. 11).
# The outcomes hold for every gain, the door width and v_min changed by 10 % either way
# (test/core/test_paper_cases.py checks a sample of these).
name: case2
step: 0.05          # s; 20 Hz control
duration: 200.0     # s of simulated time
gains:
  k_att: 1.0          # attraction U = 1/2 k rho^2
  eta_obstacle: 300.0 # obstacle repulsion gain
  rho0_obstacle: 3.0  # m, obstacle influence distance
  eta_robot: 1000.0   # robot-robot repulsion gain
  rho0_robot: 6.0     # m, robot-robot influence distance
control:
  k_v: 0.5            # v = min(v_max, k_v |F|) cos(heading error)
  k_w: 2.0            # w = k_w * heading error
  goal_tolerance: 0.5 # m
defaults:
  radius: 1.0         # m
  v_max: 2.0          # m/s
  w_max: 2.0          # rad/s
  a_max: 2.0          # m/s^2
  alpha_max: 4.0      # rad/s^2
robots:
  - name: robot1
    start: [1.0, 10.0, 0.0]
    goal: [55.0, 50.0]
    master: true
  - name: robot2
    start: [120.0, 20.0, 3.141592653589793]
    goal: [65.0, 50.0]
obstacles:
  - wall: {from: [-10.0, 25.0], to: [56.75, 35.0], thickness: 1.0}
  - wall: {from: [63.25, 35.0], to: [135.0, 25.0], thickness: 1.0}
supervisor:
  enabled: true
  v_min: 0.8          # m/s
  d_min: 1.0          # m
  # The braking governor (on by default for every strategy: no robot approaches anything
  # faster than it can stop) stays on here. It never binds in this case: with
  # `governor: false` (the paper's rule as the paper states it) both runs, with and without
  # the supervisor, are the same bit for bit (test/core/test_strategy_plugins.py), so the
  # three outcomes are the paper's either way; on, the file stays collision-free when its
  # strategy is changed (vortex_follow's boundary following relies on the governor).
stuck:
  speed_fraction: 0.05  # stuck: |v| < 5 % of v_max ...
  window: 5.0           # ... for 5 s, while not at its goal (farther than goal_tolerance,
                        # whatever the supervisor's d_min)
