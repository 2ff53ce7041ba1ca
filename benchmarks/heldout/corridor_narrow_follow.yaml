# Held-out scene (hand-written): two rooms joined by a 10 m corridor only 2.5 radii wide
# (0.75 m for 0.3 m robots: 7.5 cm each side). Two robots go through it one behind the other,
# from the left room to goals in the right room.
name: corridor_narrow_follow
defaults: {radius: 0.3, v_max: 0.6, w_max: 2.0, a_max: 1.5, alpha_max: 4.0}
robots:
  - {name: lead, start: [2.0, 3.5, 0.0], goal: [22.0, 4.5], master: true}
  - {name: follow, start: [2.0, 1.5, 0.0], goal: [22.0, 2.0]}
obstacles:
  # left room 0..6 x 0..6, right room 16..24 x 0..6, corridor 6..16 at y 2.625..3.375
  - {wall: {from: [0, 0], to: [6, 0], thickness: 0.2}}
  - {wall: {from: [0, 6], to: [6, 6], thickness: 0.2}}
  - {wall: {from: [0, 0], to: [0, 6], thickness: 0.2}}
  - {wall: {from: [6, 0], to: [6, 2.525], thickness: 0.2}}
  - {wall: {from: [6, 3.475], to: [6, 6], thickness: 0.2}}
  - {wall: {from: [6, 2.525], to: [16, 2.525], thickness: 0.2}}
  - {wall: {from: [6, 3.475], to: [16, 3.475], thickness: 0.2}}
  - {wall: {from: [16, 0], to: [16, 2.525], thickness: 0.2}}
  - {wall: {from: [16, 3.475], to: [16, 6], thickness: 0.2}}
  - {wall: {from: [16, 0], to: [24, 0], thickness: 0.2}}
  - {wall: {from: [16, 6], to: [24, 6], thickness: 0.2}}
  - {wall: {from: [24, 0], to: [24, 6], thickness: 0.2}}
supervisor: {enabled: true, strategy: paper}
