<?xml version="1.0"?>
<!DOCTYPE robot [
  <!ENTITY xxe SYSTEM "file:///etc/passwd">
]>
<robot name="xxe">
  <link name="base"><!-- &xxe; -->
  </link>
  <link name="link1">
    <inertial><mass value="1.0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>
  <joint name="&xxe;" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
  </joint>
</robot>
