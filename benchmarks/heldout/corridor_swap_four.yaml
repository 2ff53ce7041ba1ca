# Held-out scene (hand-written): four 0.4 m robots, two from each end, swap through a 30 m
# corridor 2.6 m wide (6.5 radii). Goals queued along the corridor axis, 3 m apart.
name: corridor_swap_four
defaults: {radius: 0.4, v_max: 1.2, w_max: 2.5, a_max: 1.5, alpha_max: 5.0}
robots:
  - {name: e1, start: [2.0, 0.3, 0.0], goal: [28.0, -0.2], master: true}
  - {name: e2, start: [5.0, -0.3, 0.0], goal: [25.0, 0.2]}
  - {name: w1, start: [28.0, -0.2, 3.14159], goal: [2.0, 0.2]}
  - {name: w2, start: [25.0, 0.3, 3.14159], goal: [5.0, -0.3]}
obstacles:
  - {wall: {from: [-3, 1.5], to: [33, 1.5], thickness: 0.4}}
  - {wall: {from: [-3, -1.5], to: [33, -1.5], thickness: 0.4}}
supervisor: {enabled: true, strategy: paper}
