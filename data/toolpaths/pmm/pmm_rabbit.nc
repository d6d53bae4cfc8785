(Wen et al.: rabbit-shaped outline on the PMM, variable curvature and sharp corners)
(3000 mm/min at z -1150, tool tilted 10 deg toward azimuth 45 deg; make_toolpaths.py)
G21 G90 G94 G17 G91.1
G0 X-32.521209 Y6.381557 Z-1150 A45 B10
G3 X39.961524 Y-20 I20.521209 J-56.381557 F3000
G1 X58 Y-0.980762
G3 X37.790555 Y54.544233 I-15 J25.980762
G1 X46 Y100
G3 X30 Y100 I-8 J0
G1 X26 Y56
G1 X13 Y95
G3 X-1 Y95 I-7 J0
G1 X10 Y45
G1 X-32.521209 Y6.381557
M2
