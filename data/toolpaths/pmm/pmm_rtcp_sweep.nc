(Wen et al.: RTCP test on the PMM, tool tip fixed at home, tool axis sweeping)
(A = azimuth phi, B = tilt theta of the tool axis; made by make_toolpaths.py)
G21 G90 G94 G17
G0 X0 Y0 Z-1150 A0 B0
G1 B10 F600 (tilt to 10 deg)
G1 A360 F800 (one turn at 800 deg/min)
G1 A720 F1200 (one turn at 1200 deg/min)
G1 A1080 F1500 (one turn at 1500 deg/min)
G1 B15 F600 (tilt to 15 deg)
G1 A1440 F800 (one turn at 800 deg/min)
G1 A1800 F1200 (one turn at 1200 deg/min)
G1 A2160 F1500 (one turn at 1500 deg/min)
M2
