# Held-out scene (hand-written): a straight wall 10 m long with one 1.4 m door at
# x = -2.00 (30% along it, not the middle); two 0.3 m robots start below it on both
# sides of the door, 3.0 m away, goals above. The way round the wall's ends is
# 5+ m each way: a strategy that only finds the ends takes a long time or fails.
name: long_door_10
defaults: {radius: 0.3, v_max: 0.6, w_max: 2.0, a_max: 1.0, alpha_max: 4.0}
robots:
  - {name: r1, start: [-5.000, -3.000, 1.4219], goal: [-4.100, 3.000], master: true}
  - {name: r2, start: [0.500, -2.400, 1.6409], goal: [0.100, 3.300]}
obstacles:
  - {wall: {from: [-5.000, 0], to: [-2.700, 0], thickness: 0.2}}
  - {wall: {from: [-1.300, 0], to: [5.000, 0], thickness: 0.2}}
supervisor: {enabled: true, strategy: paper}
