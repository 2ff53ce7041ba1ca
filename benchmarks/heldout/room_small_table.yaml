# Held-out scene (hand-written, not from `apf-multi scenario`): four 0.2 m robots at
# 0.5 m/s in a 10 m x 8 m room with a table in the middle and a cabinet; goals near the
# walls (0.35-0.6 m clearance). No gains: the scale-free defaults apply.
name: room_small_table
defaults: {radius: 0.2, v_max: 0.5, w_max: 2.0, a_max: 1.0, alpha_max: 4.0}
robots:
  - {name: r1, start: [1.0, 1.0, 0.0], goal: [9.2, 7.0], master: true}
  - {name: r2, start: [9.0, 1.0, 3.14], goal: [0.75, 6.6]}
  - {name: r3, start: [1.0, 7.0, 0.0], goal: [8.8, 0.8]}
  - {name: r4, start: [9.0, 7.0, 3.14], goal: [0.8, 1.4]}
obstacles:
  - {wall: {from: [0.0, 0.0], to: [10.0, 0.0], thickness: 0.2}}
  - {wall: {from: [10.0, 0.0], to: [10.0, 8.0], thickness: 0.2}}
  - {wall: {from: [10.0, 8.0], to: [0.0, 8.0], thickness: 0.2}}
  - {wall: {from: [0.0, 8.0], to: [0.0, 0.0], thickness: 0.2}}
  - {box: {center: [5.0, 4.0], size: [2.4, 1.2]}}
  - {box: {center: [5.0, 7.6], size: [1.6, 0.6]}}
  - {circle: {center: [2.5, 4.0], radius: 0.3}}
  - {circle: {center: [7.5, 4.0], radius: 0.3}}
supervisor: {enabled: true, strategy: paper}
