(drilling, canned cycles, made by tests/programs/make_programs.py)
G21 G90 G17 G94
T3 M6
S3000 M3
G0 X0 Y0 Z10
G99 G81 X10 Y10 Z-5 R2 F200
X20
X30
G98 G83 X10 Y30 Z-12 R2 Q3 F150
X20
G80
G0 Z20
M5
M30
