# Held-out scene (hand-written): four 0.5 m robots at 2 m/s with weak brakes (a_max 0.5 m/s^2:
# 4 m to stop) cross diagonally through a 24 m square with five pillars.
name: weak_brakes_cross
defaults: {radius: 0.5, v_max: 2.0, w_max: 2.0, a_max: 0.5, alpha_max: 4.0}
robots:
  - {name: a, start: [0.0, 0.0, 0.785], goal: [24.0, 24.0], master: true}
  - {name: b, start: [24.0, 24.0, -2.356], goal: [0.0, 0.0]}
  - {name: c, start: [0.0, 24.0, -0.785], goal: [24.0, 0.0]}
  - {name: d, start: [24.0, 0.0, 2.356], goal: [0.0, 24.0]}
obstacles:
  - {circle: {center: [12.0, 12.0], radius: 1.2}}
  - {circle: {center: [6.0, 12.0], radius: 0.8}}
  - {circle: {center: [18.0, 12.0], radius: 0.8}}
  - {circle: {center: [12.0, 6.0], radius: 0.8}}
  - {circle: {center: [12.0, 18.0], radius: 0.8}}
supervisor: {enabled: true, strategy: paper}
