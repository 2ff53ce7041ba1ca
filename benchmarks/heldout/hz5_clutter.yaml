# Held-out scene (hand-written): 5 Hz control (step 0.2 s) for four 0.5 m robots at 1.5 m/s
# (0.3 m, 0.6 radii, per step) crossing a cluttered 20 m field.
name: hz5_clutter
step: 0.2
defaults: {radius: 0.5, v_max: 1.5, w_max: 2.0, a_max: 1.5, alpha_max: 4.0}
robots:
  - {name: a, start: [0.0, 2.0, 0.0], goal: [20.0, 18.0], master: true}
  - {name: b, start: [20.0, 2.0, 3.14159], goal: [0.0, 17.0]}
  - {name: c, start: [10.0, 0.0, 1.5708], goal: [11.0, 20.0]}
  - {name: d, start: [0.0, 12.0, 0.0], goal: [20.0, 8.0]}
obstacles:
  - {circle: {center: [5.0, 6.0], radius: 1.0}}
  - {box: {center: [10.0, 10.0], size: [3.0, 1.5], yaw: 0.4}}
  - {circle: {center: [15.0, 5.0], radius: 1.2}}
  - {box: {center: [6.0, 14.0], size: [1.5, 2.5]}}
  - {circle: {center: [14.0, 15.0], radius: 0.8}}
  - {box: {center: [17.0, 11.0], size: [1.0, 3.0], yaw: -0.3}}
supervisor: {enabled: true, strategy: paper}
