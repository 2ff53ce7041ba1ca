# Held-out scene (hand-written): a straight wall 150 m long with one 4.5 m door at
# x = -22.50 (35% along it, not the middle); two 1.0 m robots start below it on both
# sides of the door, 15.0 m away, goals above. The way round the wall's ends is
# 75+ m each way: a strategy that only finds the ends takes a long time or fails.
name: long_door_150
defaults: {radius: 1.0, v_max: 2.0, w_max: 2.0, a_max: 2.0, alpha_max: 4.0}
robots:
  - {name: r1, start: [-67.500, -15.000, 0.7016], goal: [-32.000, 15.000], master: true}
  - {name: r2, start: [15.000, -12.000, 2.3473], goal: [-13.000, 16.500]}
obstacles:
  - {wall: {from: [-75.000, 0], to: [-24.750, 0], thickness: 1.0}}
  - {wall: {from: [-20.250, 0], to: [75.000, 0], thickness: 1.0}}
supervisor: {enabled: true, strategy: paper}
