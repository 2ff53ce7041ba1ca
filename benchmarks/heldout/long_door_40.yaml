# Held-out scene (hand-written): a straight wall 40 m long with one 2.2 m door at
# x = 8.00 (70% along it, not the middle); two 0.5 m robots start below it on both
# sides of the door, 4.0 m away, goals above. The way round the wall's ends is
# 20+ m each way: a strategy that only finds the ends takes a long time or fails.
name: long_door_40
defaults: {radius: 0.5, v_max: 1.0, w_max: 2.0, a_max: 1.5, alpha_max: 4.0}
robots:
  - {name: r1, start: [-4.000, -4.000, 0.7266], goal: [5.000, 4.000], master: true}
  - {name: r2, start: [18.000, -3.200, 2.3151], goal: [11.000, 4.400]}
obstacles:
  - {wall: {from: [-20.000, 0], to: [6.900, 0], thickness: 0.2}}
  - {wall: {from: [9.100, 0], to: [20.000, 0], thickness: 0.2}}
supervisor: {enabled: true, strategy: paper}
