<?xml version="1.0"?>
<!-- The trt-ac machine of trt_ac.toml as a URDF (metres, radians): the same as
     kinematics/trt.py with pivot (0, 20, -50) mm, tool length 100 mm and conventional
     directions (the table turns opposite to the tool-relative +A and +C, hence the negative
     joint axes). X, Y, Z move the spindle; the tool tip is 100 mm below the Z reference. -->
<robot name="trt_ac">
  <link name="base"/>
  <link name="x_slide"/>
  <link name="y_slide"/>
  <link name="spindle"/>
  <link name="tool_tip"/>
  <link name="a_table"/>
  <link name="workpiece"/>
  <joint name="X" type="prismatic">
    <parent link="base"/><child link="x_slide"/>
    <axis xyz="1 0 0"/><limit lower="-0.4" upper="0.4" effort="1000" velocity="0.5"/>
  </joint>
  <joint name="Y" type="prismatic">
    <parent link="x_slide"/><child link="y_slide"/>
    <axis xyz="0 1 0"/><limit lower="-0.3" upper="0.3" effort="1000" velocity="0.5"/>
  </joint>
  <joint name="Z" type="prismatic">
    <parent link="y_slide"/><child link="spindle"/>
    <axis xyz="0 0 1"/><limit lower="-0.3" upper="0.4" effort="1000" velocity="0.5"/>
  </joint>
  <joint name="tool" type="fixed">
    <parent link="spindle"/><child link="tool_tip"/><origin xyz="0 0 -0.1"/>
  </joint>
  <joint name="A" type="revolute">
    <parent link="base"/><child link="a_table"/>
    <origin xyz="0 0 0"/><axis xyz="-1 0 0"/>
    <limit lower="-1.5708" upper="0.5236" effort="1000" velocity="1.6"/>
  </joint>
  <joint name="C" type="revolute">
    <parent link="a_table"/><child link="workpiece"/>
    <origin xyz="0 0.02 -0.05"/><axis xyz="0 0 -1"/>
    <limit lower="-1000" upper="1000" effort="1000" velocity="3.2"/>
  </joint>
</robot>
