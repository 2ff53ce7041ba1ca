# Held-out scene (hand-written): three 0.25 m robots (0.4 m/s, 0.8 m/s^2) in a 6 m x 5 m
# storeroom with shelves along two walls and a pallet in the middle; goals in front of the
# shelves, 0.3-0.4 m from them.
name: room_shelves
defaults: {radius: 0.25, v_max: 0.4, w_max: 1.5, a_max: 0.8, alpha_max: 3.0}
robots:
  - {name: s1, start: [0.8, 0.8, 0.0], goal: [4.5, 3.85], master: true}
  - {name: s2, start: [4.6, 0.6, 3.14159], goal: [1.2, 3.9]}
  - {name: s3, start: [3.0, 4.0, -1.5708], goal: [4.85, 1.2]}
obstacles:
  - {wall: {from: [0, 0], to: [6, 0], thickness: 0.15}}
  - {wall: {from: [6, 0], to: [6, 5], thickness: 0.15}}
  - {wall: {from: [6, 5], to: [0, 5], thickness: 0.15}}
  - {wall: {from: [0, 5], to: [0, 0], thickness: 0.15}}
  - {box: {center: [1.5, 4.65], size: [2.6, 0.55]}}   # shelf along the top wall, left
  - {box: {center: [4.7, 4.65], size: [2.2, 0.55]}}   # shelf along the top wall, right
  - {box: {center: [5.65, 2.0], size: [0.55, 2.4]}}   # shelf along the right wall
  - {box: {center: [3.0, 2.3], size: [1.2, 1.0], yaw: 0.2}}   # pallet
supervisor: {enabled: true, strategy: paper}
