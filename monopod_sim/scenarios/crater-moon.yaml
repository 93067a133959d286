name: crater-moon
description: Figs 5-7 - the shallow crater (4 m wide, 8 cm deep; stiff non-deformable rims grading to a soft, very deformable centre) on Moon.
gravity: 1.622
terrain: {kind: crater, rim_soil: stiff, centre_soil: {k_g: 80000.0, mu_s: 0.5, mu_c: 0.4, a: 2.0, beta: 1.0}, width_m: 4.0, depth_m: 0.08, centre_x_m: 4.0}
initial: {height_m: 0.32, speed_mps: 0.6}
controller: {kind: xmp, speed_mps: 0.6, clearance_m: 0.32}
duration_s: 30.0
seed: 0
