# Held-out scene (hand-written): a U-shaped cup 5 m deep and 4.0 m wide inside,
# open toward the robot (0.5 m, 1.0 m/s); its goal is behind the cup's bottom. A single-robot
# local minimum of the plain field.
name: cup_5
defaults: {radius: 0.5, v_max: 1.0, w_max: 2.0, a_max: 1.5, alpha_max: 4.0}
robots:
  - {name: r1, start: [-9.000, 0.300, 0.0000], goal: [3.800, -0.200], master: true}
obstacles:
  - {box: {center: [0.150, 0], size: [0.3, 4.600]}}
  - {box: {center: [-2.500, 2.150], size: [5, 0.3]}}
  - {box: {center: [-2.500, -2.150], size: [5, 0.3]}}
supervisor: {enabled: true, strategy: paper}
