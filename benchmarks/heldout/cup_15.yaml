# Held-out scene (hand-written): a U-shaped cup 15 m deep and 8.0 m wide inside,
# open toward the robot (1.0 m, 2.0 m/s); its goal is behind the cup's bottom. A single-robot
# local minimum of the plain field.
name: cup_15
defaults: {radius: 1.0, v_max: 2.0, w_max: 2.0, a_max: 1.5, alpha_max: 4.0}
robots:
  - {name: r1, start: [-24.000, 0.600, 0.0000], goal: [7.600, -0.400], master: true}
obstacles:
  - {box: {center: [0.300, 0], size: [0.6, 9.200]}}
  - {box: {center: [-7.500, 4.300], size: [15, 0.6]}}
  - {box: {center: [-7.500, -4.300], size: [15, 0.6]}}
supervisor: {enabled: true, strategy: paper}
