<?xml version="1.0"?>
<!--
  The 2-DOF arm of Su, Zheng and Mercorelli (2020), eqs. (61)-(64).

  Two point masses in a vertical plane (the y-z plane, gravity along -z), q measured from the
  horizontal: link masses m1 = 0.5 kg at r1 = 1.0 m on link 1, m2 = 1.5 kg at r2 = 0.8 m from
  joint 2, and a rotor inertia J1 = J2 = 5.0 kg m^2 on each joint, which adds to M_ii only.

  Extensions read by fixedtime_robot.robots (URDF itself has no field for these):
  - <drake:rotor_inertia value="J"/> and <drake:gear_ratio value="G"/> inside a transmission's
    <actuator>: Drake's convention. The reflected inertia G^2 J becomes Pinocchio's
    model.armature of the transmission's joint.
  - <fixedtime:gravity xyz="gx gy gz"/> at robot level: the gravity vector [m/s^2]. The paper
    uses g = 9.8.
-->
<robot name="su2020_2dof" xmlns:drake="http://drake.mit.edu" xmlns:fixedtime="urn:fixedtime-robot">
  <fixedtime:gravity xyz="0 0 -9.8"/>

  <link name="base_link"/>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.14159265" upper="3.14159265" effort="100" velocity="20"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="0 1.0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 1.0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.14159265" upper="3.14159265" effort="50" velocity="20"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="0 0.8 0" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>

  <!-- The point mass of link 2, as a frame for the end-effector path. -->
  <joint name="tool_joint" type="fixed">
    <parent link="link2"/>
    <child link="tool"/>
    <origin xyz="0 0.8 0" rpy="0 0 0"/>
  </joint>
  <link name="tool"/>

  <transmission name="transmission1">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint1">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="motor1">
      <drake:rotor_inertia value="5.0"/>
      <drake:gear_ratio value="1.0"/>
    </actuator>
  </transmission>

  <transmission name="transmission2">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint2">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="motor2">
      <drake:rotor_inertia value="5.0"/>
      <drake:gear_ratio value="1.0"/>
    </actuator>
  </transmission>
</robot>
