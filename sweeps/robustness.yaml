# Robustness campaign (x-MP issue): 50 random +-5 deg terrains x 3 soils x 3 gravities x 2
# sensor-noise seeds. A run succeeds when the body crosses x = 15 m without a fall; `monopod
# sweep` writes one row per run (x_max_m, status, ...), so failures can be listed by terrain
# seed. The second noise seed shows that no pass hinges on one chaotic trajectory.
base: fig4-mars-rough
set:
  duration_s: 30.0
  terrain.max_inclination_deg: 5.0
grid:
  terrain.seed: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23, 24, 25, 26, 27, 28, 29, 30, 31, 32, 33, 34, 35, 36, 37, 38, 39, 40, 41, 42, 43, 44, 45, 46, 47, 48, 49]
  terrain.soil: [soft, moderate, stiff]
  gravity: [9.81, 3.711, 1.622]
  seed: [0, 1]
out: robustness.csv
