# Held-out scene: the paper's case 2 (2 m robots, 150 m workspace) with no gains at all: the
# scale-free defaults (which for this robot are the file's gains) and the default duration.
name: paper_case2_gainless
defaults: {radius: 1.0, v_max: 2.0, w_max: 2.0, a_max: 2.0, alpha_max: 4.0}
robots:
  - {name: robot1, start: [1.0, 10.0, 0.0], goal: [55.0, 50.0], master: true}
  - {name: robot2, start: [120.0, 20.0, 3.141592653589793], goal: [65.0, 50.0]}
obstacles:
  - {wall: {from: [-10.0, 25.0], to: [56.75, 35.0], thickness: 1.0}}
  - {wall: {from: [63.25, 35.0], to: [135.0, 25.0], thickness: 1.0}}
supervisor: {enabled: true, strategy: paper}
