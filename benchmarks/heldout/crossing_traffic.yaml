# Held-out scene (hand-written): two corridors 4 m wide cross at right angles; three 0.4 m
# robots go east, three go north, through the same intersection at the same time.
name: crossing_traffic
defaults: {radius: 0.4, v_max: 1.0, w_max: 2.0, a_max: 1.5, alpha_max: 4.0}
robots:
  - {name: e1, start: [-12.0, 1.0, 0.0], goal: [12.0, 1.0], master: true}
  - {name: e2, start: [-15.0, -1.0, 0.0], goal: [9.0, -1.0]}
  - {name: e3, start: [-18.0, 0.0, 0.0], goal: [15.0, 0.0]}
  - {name: n1, start: [-1.0, -12.0, 1.5708], goal: [-1.0, 12.0]}
  - {name: n2, start: [1.0, -15.0, 1.5708], goal: [1.0, 9.0]}
  - {name: n3, start: [0.0, -18.0, 1.5708], goal: [0.0, 15.0]}
obstacles:
  # four blocks leave the corridors |y| < 2 and |x| < 2
  - {box: {center: [-11.0, -11.0], size: [18.0, 18.0]}}
  - {box: {center: [11.0, -11.0], size: [18.0, 18.0]}}
  - {box: {center: [-11.0, 11.0], size: [18.0, 18.0]}}
  - {box: {center: [11.0, 11.0], size: [18.0, 18.0]}}
supervisor: {enabled: true, strategy: paper}
