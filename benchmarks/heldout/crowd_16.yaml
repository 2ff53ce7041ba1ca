# Held-out scene (hand-written): 16 robots (0.4 m, 1 m/s) on a 10 m circle swap to the
# opposite points (angles perturbed by 0.03 sin(7 i) rad).
name: crowd_16
defaults: {radius: 0.4, v_max: 1.0, w_max: 2.0, a_max: 1.5, alpha_max: 4.0}
robots:
  - {name: c00, start: [10.000, 0.000, 3.1916], goal: [-10.000, -0.000], master: true}
  - {name: c01, start: [9.162, 4.008, 3.5045], goal: [-9.162, -4.008]}
  - {name: c02, start: [6.858, 7.278, 4.0047], goal: [-6.858, -7.278]}
  - {name: c03, start: [3.594, 9.332, 4.2992], goal: [-3.594, -9.332]}
  - {name: c04, start: [-0.081, 10.000, 4.7627], goal: [0.081, -10.000]}
  - {name: c05, start: [-3.708, 9.287, 5.0543], goal: [3.708, -9.287]}
  - {name: c06, start: [-6.874, 7.263, 5.5033], goal: [6.874, -7.263]}
  - {name: c07, start: [-9.126, 4.090, 5.8345], goal: [9.126, -4.090]}
  - {name: c08, start: [-9.999, 0.156, 6.2887], goal: [9.999, -0.156]}
  - {name: c09, start: [-9.219, -3.873, 6.6663], goal: [9.219, 3.873]}
  - {name: c10, start: [-6.905, -7.233, 7.0995], goal: [6.905, 7.233]}
  - {name: c11, start: [-3.548, -9.349, 7.4906], goal: [3.548, 9.349]}
  - {name: c12, start: [0.220, -9.998, 7.8696], goal: [-0.220, 9.998]}
  - {name: c13, start: [3.856, -9.227, 8.2632], goal: [-3.856, 9.227]}
  - {name: c14, start: [6.948, -7.192, 8.6022], goal: [-6.948, 7.192]}
  - {name: c15, start: [9.123, -4.094, 9.0292], goal: [-9.123, 4.094]}
supervisor: {enabled: true, strategy: paper}
