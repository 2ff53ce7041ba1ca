# Held-out scene (hand-written): a U-shaped cup 2 m deep and 2.5 m wide inside,
# open toward the robot (0.4 m, 1.0 m/s); its goal is behind the cup's bottom. A single-robot
# local minimum of the plain field.
name: cup_2
defaults: {radius: 0.4, v_max: 1.0, w_max: 2.0, a_max: 1.5, alpha_max: 4.0}
robots:
  - {name: r1, start: [-6.000, 0.188, 0.0000], goal: [2.900, -0.125], master: true}
obstacles:
  - {box: {center: [0.150, 0], size: [0.3, 3.100]}}
  - {box: {center: [-1.000, 1.400], size: [2, 0.3]}}
  - {box: {center: [-1.000, -1.400], size: [2, 0.3]}}
supervisor: {enabled: true, strategy: paper}
