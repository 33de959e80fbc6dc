image: example_office.pgm
mode: trinary
resolution: 0.5
origin: [-10.0, -10.0, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
