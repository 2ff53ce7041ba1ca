# Held-out scene (hand-written): two 0.5 m robots swap ends of a 20 m corridor 2.5 m wide
# (5 radii: they fit side by side with 0.5 m to spare). No gains: defaults.
name: corridor_swap
defaults: {radius: 0.5, v_max: 1.0, w_max: 2.0, a_max: 1.5, alpha_max: 4.0}
robots:
  - {name: east, start: [1.5, 0.1, 0.0], goal: [18.5, -0.1], master: true}
  - {name: west, start: [18.5, -0.05, 3.14159], goal: [1.5, 0.05]}
obstacles:
  - {wall: {from: [-3, 1.45], to: [23, 1.45], thickness: 0.4}}
  - {wall: {from: [-3, -1.45], to: [23, -1.45], thickness: 0.4}}
supervisor: {enabled: true, strategy: paper}
