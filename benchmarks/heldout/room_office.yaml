# Held-out scene (hand-written): an 8 m x 6 m office with two desks, a cupboard and a round
# table, a 1 m door in a partition wall; four 0.2 m robots (0.5 m/s), two of them must go
# through the door, goals beside furniture and walls.
name: room_office
defaults: {radius: 0.2, v_max: 0.5, w_max: 2.0, a_max: 1.2, alpha_max: 4.0}
robots:
  - {name: o1, start: [0.6, 0.6, 0.0], goal: [7.3, 5.3], master: true}
  - {name: o2, start: [7.4, 0.6, 3.14159], goal: [0.7, 5.2]}
  - {name: o3, start: [1.0, 5.3, 0.0], goal: [6.8, 0.8]}
  - {name: o4, start: [3.0, 1.0, 1.5708], goal: [2.0, 3.3]}
obstacles:
  - {wall: {from: [0, 0], to: [8, 0], thickness: 0.15}}
  - {wall: {from: [8, 0], to: [8, 6], thickness: 0.15}}
  - {wall: {from: [8, 6], to: [0, 6], thickness: 0.15}}
  - {wall: {from: [0, 6], to: [0, 0], thickness: 0.15}}
  - {wall: {from: [4.5, 0], to: [4.5, 2.5], thickness: 0.12}}   # partition, door 2.5..3.5
  - {wall: {from: [4.5, 3.5], to: [4.5, 6], thickness: 0.12}}
  - {box: {center: [1.6, 2.0], size: [1.6, 0.8]}}     # desk
  - {box: {center: [6.3, 3.0], size: [0.8, 1.6]}}     # desk
  - {box: {center: [2.5, 5.7], size: [1.2, 0.45]}}    # cupboard against the top wall
  - {circle: {center: [6.5, 4.9], radius: 0.4}}       # round table
supervisor: {enabled: true, strategy: paper}
