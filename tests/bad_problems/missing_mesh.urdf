<?xml version="1.0"?>
<!-- a bad hand for graspopt's tests: a collision mesh that is not there -->
<robot name="bad_hand">
  <link name="palm">
    <collision><geometry><mesh filename="meshes/no_such_palm.stl"/></geometry></collision>
  </link>
  <joint name="j1" type="revolute">
    <parent link="palm"/><child link="f1"/><origin xyz="0.02 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/>
  </joint>
  <link name="f1"><collision><geometry><sphere radius="0.005"/></geometry></collision></link>
  <joint name="j2" type="revolute">
    <parent link="palm"/><child link="f2"/><origin xyz="-0.02 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/>
  </joint>
  <link name="f2"><collision><geometry><sphere radius="0.005"/></geometry></collision></link>
</robot>
