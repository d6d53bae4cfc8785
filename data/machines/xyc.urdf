<?xml version="1.0"?>
<!-- Sato's XYC apparatus as a URDF (metres, radians), the same machine as kinematics/xyc.py
     with rotation_center = (0, 0) and rotation_sign = +1. The spindle chain: Z moves the tool
     tip. The table chain: X and Y move the table (so the tool moves +X, +Y relative to it), and
     C turns the workpiece counter-clockwise seen from +Z. -->
<robot name="sato_xyc">
  <link name="base"/>
  <link name="spindle"/>
  <link name="tool_tip"/>
  <link name="x_slide"/>
  <link name="y_slide"/>
  <link name="workpiece"/>
  <joint name="Z" type="prismatic">
    <parent link="base"/><child link="spindle"/>
    <axis xyz="0 0 1"/><limit lower="-0.1" upper="0.1" effort="1000" velocity="0.1"/>
  </joint>
  <joint name="tool" type="fixed">
    <parent link="spindle"/><child link="tool_tip"/><origin xyz="0 0 0"/>
  </joint>
  <joint name="X" type="prismatic">
    <parent link="base"/><child link="x_slide"/>
    <axis xyz="-1 0 0"/><limit lower="-0.2" upper="0.2" effort="1000" velocity="0.25"/>
  </joint>
  <joint name="Y" type="prismatic">
    <parent link="x_slide"/><child link="y_slide"/>
    <axis xyz="0 -1 0"/><limit lower="-0.2" upper="0.2" effort="1000" velocity="0.25"/>
  </joint>
  <joint name="C" type="revolute">
    <parent link="y_slide"/><child link="workpiece"/>
    <origin xyz="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1000" upper="1000" effort="1000" velocity="3.2"/>
  </joint>
</robot>
