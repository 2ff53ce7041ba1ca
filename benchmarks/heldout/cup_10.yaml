# Held-out scene (hand-written): a U-shaped cup 10 m deep and 5.0 m wide inside,
# open toward the robot (0.5 m, 1.2 m/s); its goal is behind the cup's bottom. A single-robot
# local minimum of the plain field.
name: cup_10
defaults: {radius: 0.5, v_max: 1.2, w_max: 2.0, a_max: 1.5, alpha_max: 4.0}
robots:
  - {name: r1, start: [-16.000, 0.375, 0.0000], goal: [4.800, -0.250], master: true}
obstacles:
  - {box: {center: [0.150, 0], size: [0.3, 5.600]}}
  - {box: {center: [-5.000, 2.650], size: [10, 0.3]}}
  - {box: {center: [-5.000, -2.650], size: [10, 0.3]}}
supervisor: {enabled: true, strategy: paper}
