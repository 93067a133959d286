name: fig4-mars-rough
description: Fig 4 - Mars, random rough terrain (max inclination 2 deg), stiff ground.
gravity: 3.711
terrain: {kind: rough, soil: stiff, max_inclination_deg: 2.0, seed: 4}
initial: {height_m: 0.32, speed_mps: 0.6}
controller: {kind: xmp, speed_mps: 0.6, clearance_m: 0.32}
duration_s: 30.0
seed: 0
