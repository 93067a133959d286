name: flat-stiff
description: Flat stiff ground (section 5 soil) on Earth.
gravity: 9.81
terrain: {kind: flat, soil: stiff}
initial: {height_m: 0.32, speed_mps: 0.6}
controller: {kind: xmp, speed_mps: 0.6, clearance_m: 0.32}
duration_s: 20.0
seed: 0
