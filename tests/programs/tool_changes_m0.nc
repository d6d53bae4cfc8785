(two tools with M0 and M1, made by tests/programs/make_programs.py)
G21 G90 G17 G94
T1 M6
S8000 M3
G0 X0 Y0 Z5
G1 Z-1 F200
G1 X40 F1000
G1 Y20
G0 Z5
M5
M0 (operator: check the first tool)
T2 M6
S10000 M3
G0 X-20 Y-20
G1 Z-0.5 F200
G2 X-20 Y-20 I10 J0 F800
G0 Z5
M1
M5
M30
