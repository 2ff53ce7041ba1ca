# Held-out scene (hand-written): a mixed fleet (0.2 m / 0.5 m/s, 0.5 m / 1 m/s, 1 m / 1.5 m/s
# with weak brakes, 1.5 m / 2 m/s) crosses a 30 m plaza with four pillars, every robot to the
# opposite side.
name: mixed_fleet_plaza
defaults: {w_max: 2.0, alpha_max: 4.0}
robots:
  - {name: tiny, start: [0.0, 15.0, 0.0], goal: [30.0, 15.0], radius: 0.2, v_max: 0.5, a_max: 1.0, master: true}
  - {name: small, start: [30.0, 14.0, 3.14159], goal: [0.0, 13.0], radius: 0.5, v_max: 1.0, a_max: 1.5}
  - {name: big, start: [15.0, 0.0, 1.5708], goal: [16.0, 30.0], radius: 1.0, v_max: 1.5, a_max: 0.8}
  - {name: huge, start: [14.0, 30.0, -1.5708], goal: [13.0, 0.0], radius: 1.5, v_max: 2.0, a_max: 1.0, w_max: 1.0}
obstacles:
  - {circle: {center: [10.0, 10.0], radius: 1.5}}
  - {circle: {center: [20.0, 10.0], radius: 1.5}}
  - {circle: {center: [10.0, 20.0], radius: 1.5}}
  - {circle: {center: [20.0, 20.0], radius: 1.5}}
supervisor: {enabled: true, strategy: paper}
