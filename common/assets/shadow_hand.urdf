<?xml version="1.0"?>
<!-- ShadowHand without forearm and wrist, palm as the root link (unidex).
     Palm frame: +z along the fingers, the first finger toward +x, the palm faces -y.
     Lengths in metres, angles in radians, masses in kg, efforts in N*m (position actuators:
     kp 1, joint damping 0.1). Collision geometry is capsules and boxes only, so the hand SDF
     is analytic; capsules run along +z of their link from its origin. The distal joints
     FFJ0/MFJ0/RFJ0/LFJ0 follow J1 through the tendon (mimic, J0 = 1.14 * J1, clamped to the
     J0 range). The 6-DoF floating root is added by code, not here. -->
<robot name="shadow_hand">
  <link name="palm">
    <inertial>
      <origin xyz="0.011 0 0.038"/>
      <mass value="0.3"/>
      <inertia ixx="2.5242e-04" ixy="0" ixz="0" iyy="3.4250e-04" iyz="0" izz="1.1472e-04"/>
    </inertial>
    <collision>
      <origin xyz="0.011 0 0.038"/>
      <geometry><box size="0.064 0.0222 0.098"/></geometry>
    </collision>
    <collision>
      <origin xyz="-0.032 0 0.014"/>
      <geometry><box size="0.022 0.0222 0.05"/></geometry>
    </collision>
  </link>
  <link name="ffknuckle">
    <inertial>
      <origin xyz="0 0 0"/>
      <mass value="0.008"/>
      <inertia ixx="2.0000e-06" ixy="0" ixz="0" iyy="2.0000e-06" iyz="0" izz="2.0000e-06"/>
    </inertial>
  </link>
  <joint name="FFJ3" type="revolute">
    <parent link="palm"/>
    <child link="ffknuckle"/>
    <origin xyz="0.033 0 0.095" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.349" upper="0.349" effort="0.9" velocity="3.0"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="ffproximal">
    <inertial>
      <origin xyz="0 0 0.0225"/>
      <mass value="0.014"/>
      <inertia ixx="4.3805e-06" ixy="0" ixz="0" iyy="4.3805e-06" iyz="0" izz="6.6800e-07"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.0225"/>
      <geometry><capsule radius="0.01" length="0.045"/></geometry>
    </collision>
  </link>
  <joint name="FFJ2" type="revolute">
    <parent link="ffknuckle"/>
    <child link="ffproximal"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.571" effort="0.9" velocity="3.0"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="ffmiddle">
    <inertial>
      <origin xyz="0 0 0.0125"/>
      <mass value="0.012"/>
      <inertia ixx="1.5019e-06" ixy="0" ixz="0" iyy="1.5019e-06" iyz="0" izz="3.6546e-07"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.0125"/>
      <geometry><capsule radius="0.00805" length="0.025"/></geometry>
    </collision>
  </link>
  <joint name="FFJ1" type="revolute">
    <parent link="ffproximal"/>
    <child link="ffmiddle"/>
    <origin xyz="0 0 0.045" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.571" effort="0.7245" velocity="3.0"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="ffdistal">
    <inertial>
      <origin xyz="0 0 0.012"/>
      <mass value="0.01"/>
      <inertia ixx="1.0740e-06" ixy="0" ixz="0" iyy="1.0740e-06" iyz="0" izz="2.3452e-07"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.012"/>
      <geometry><capsule radius="0.00705" length="0.024"/></geometry>
    </collision>
  </link>
  <joint name="FFJ0" type="revolute">
    <parent link="ffmiddle"/>
    <child link="ffdistal"/>
    <origin xyz="0 0 0.025" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.571" effort="0.7245" velocity="3.0"/>
    <dynamics damping="0.1"/>
    <mimic joint="FFJ1" multiplier="1.14" offset="0"/>
  </joint>
  <link name="mfknuckle">
    <inertial>
      <origin xyz="0 0 0"/>
      <mass value="0.008"/>
      <inertia ixx="2.0000e-06" ixy="0" ixz="0" iyy="2.0000e-06" iyz="0" izz="2.0000e-06"/>
    </inertial>
  </link>
  <joint name="MFJ3" type="revolute">
    <parent link="palm"/>
    <child link="mfknuckle"/>
    <origin xyz="0.011 0 0.099" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.349" upper="0.349" effort="0.9" velocity="3.0"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="mfproximal">
    <inertial>
      <origin xyz="0 0 0.0225"/>
      <mass value="0.014"/>
      <inertia ixx="4.3805e-06" ixy="0" ixz="0" iyy="4.3805e-06" iyz="0" izz="6.6800e-07"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.0225"/>
      <geometry><capsule radius="0.01" length="0.045"/></geometry>
    </collision>
  </link>
  <joint name="MFJ2" type="revolute">
    <parent link="mfknuckle"/>
    <child link="mfproximal"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.571" effort="0.9" velocity="3.0"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="mfmiddle">
    <inertial>
      <origin xyz="0 0 0.0125"/>
      <mass value="0.012"/>
      <inertia ixx="1.5019e-06" ixy="0" ixz="0" iyy="1.5019e-06" iyz="0" izz="3.6546e-07"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.0125"/>
      <geometry><capsule radius="0.00805" length="0.025"/></geometry>
    </collision>
  </link>
  <joint name="MFJ1" type="revolute">
    <parent link="mfproximal"/>
    <child link="mfmiddle"/>
    <origin xyz="0 0 0.045" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.571" effort="0.7245" velocity="3.0"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="mfdistal">
    <inertial>
      <origin xyz="0 0 0.012"/>
      <mass value="0.01"/>
      <inertia ixx="1.0740e-06" ixy="0" ixz="0" iyy="1.0740e-06" iyz="0" izz="2.3452e-07"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.012"/>
      <geometry><capsule radius="0.00705" length="0.024"/></geometry>
    </collision>
  </link>
  <joint name="MFJ0" type="revolute">
    <parent link="mfmiddle"/>
    <child link="mfdistal"/>
    <origin xyz="0 0 0.025" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.571" effort="0.7245" velocity="3.0"/>
    <dynamics damping="0.1"/>
    <mimic joint="MFJ1" multiplier="1.14" offset="0"/>
  </joint>
  <link name="rfknuckle">
    <inertial>
      <origin xyz="0 0 0"/>
      <mass value="0.008"/>
      <inertia ixx="2.0000e-06" ixy="0" ixz="0" iyy="2.0000e-06" iyz="0" izz="2.0000e-06"/>
    </inertial>
  </link>
  <joint name="RFJ3" type="revolute">
    <parent link="palm"/>
    <child link="rfknuckle"/>
    <origin xyz="-0.011 0 0.095" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.349" upper="0.349" effort="0.9" velocity="3.0"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="rfproximal">
    <inertial>
      <origin xyz="0 0 0.0225"/>
      <mass value="0.014"/>
      <inertia ixx="4.3805e-06" ixy="0" ixz="0" iyy="4.3805e-06" iyz="0" izz="6.6800e-07"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.0225"/>
      <geometry><capsule radius="0.01" length="0.045"/></geometry>
    </collision>
  </link>
  <joint name="RFJ2" type="revolute">
    <parent link="rfknuckle"/>
    <child link="rfproximal"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.571" effort="0.9" velocity="3.0"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="rfmiddle">
    <inertial>
      <origin xyz="0 0 0.0125"/>
      <mass value="0.012"/>
      <inertia ixx="1.5019e-06" ixy="0" ixz="0" iyy="1.5019e-06" iyz="0" izz="3.6546e-07"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.0125"/>
      <geometry><capsule radius="0.00805" length="0.025"/></geometry>
    </collision>
  </link>
  <joint name="RFJ1" type="revolute">
    <parent link="rfproximal"/>
    <child link="rfmiddle"/>
    <origin xyz="0 0 0.045" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.571" effort="0.7245" velocity="3.0"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="rfdistal">
    <inertial>
      <origin xyz="0 0 0.012"/>
      <mass value="0.01"/>
      <inertia ixx="1.0740e-06" ixy="0" ixz="0" iyy="1.0740e-06" iyz="0" izz="2.3452e-07"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.012"/>
      <geometry><capsule radius="0.00705" length="0.024"/></geometry>
    </collision>
  </link>
  <joint name="RFJ0" type="revolute">
    <parent link="rfmiddle"/>
    <child link="rfdistal"/>
    <origin xyz="0 0 0.025" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.571" effort="0.7245" velocity="3.0"/>
    <dynamics damping="0.1"/>
    <mimic joint="RFJ1" multiplier="1.14" offset="0"/>
  </joint>
  <link name="lfmetacarpal">
    <inertial>
      <origin xyz="-0.0165 0 0.01"/>
      <mass value="0.075"/>
      <inertia ixx="1.8705e-05" ixy="0" ixz="0" iyy="1.7881e-05" iyz="0" izz="5.3365e-06"/>
    </inertial>
    <collision>
      <origin xyz="-0.0165 0 0.01"/>
      <geometry><box size="0.019 0.0222 0.05"/></geometry>
    </collision>
  </link>
  <joint name="LFJ4" type="revolute">
    <parent link="palm"/>
    <child link="lfmetacarpal"/>
    <origin xyz="-0.017 0 0.044" rpy="0 0 0"/>
    <axis xyz="0.571 0 0.821"/>
    <limit lower="0" upper="0.785" effort="0.9" velocity="3.0"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="lfknuckle">
    <inertial>
      <origin xyz="0 0 0"/>
      <mass value="0.008"/>
      <inertia ixx="2.0000e-06" ixy="0" ixz="0" iyy="2.0000e-06" iyz="0" izz="2.0000e-06"/>
    </inertial>
  </link>
  <joint name="LFJ3" type="revolute">
    <parent link="lfmetacarpal"/>
    <child link="lfknuckle"/>
    <origin xyz="-0.017 0 0.044" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.349" upper="0.349" effort="0.9" velocity="3.0"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="lfproximal">
    <inertial>
      <origin xyz="0 0 0.0225"/>
      <mass value="0.014"/>
      <inertia ixx="4.3805e-06" ixy="0" ixz="0" iyy="4.3805e-06" iyz="0" izz="6.6800e-07"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.0225"/>
      <geometry><capsule radius="0.01" length="0.045"/></geometry>
    </collision>
  </link>
  <joint name="LFJ2" type="revolute">
    <parent link="lfknuckle"/>
    <child link="lfproximal"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.571" effort="0.9" velocity="3.0"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="lfmiddle">
    <inertial>
      <origin xyz="0 0 0.0125"/>
      <mass value="0.012"/>
      <inertia ixx="1.5019e-06" ixy="0" ixz="0" iyy="1.5019e-06" iyz="0" izz="3.6546e-07"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.0125"/>
      <geometry><capsule radius="0.00805" length="0.025"/></geometry>
    </collision>
  </link>
  <joint name="LFJ1" type="revolute">
    <parent link="lfproximal"/>
    <child link="lfmiddle"/>
    <origin xyz="0 0 0.045" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.571" effort="0.7245" velocity="3.0"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="lfdistal">
    <inertial>
      <origin xyz="0 0 0.012"/>
      <mass value="0.01"/>
      <inertia ixx="1.0740e-06" ixy="0" ixz="0" iyy="1.0740e-06" iyz="0" izz="2.3452e-07"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.012"/>
      <geometry><capsule radius="0.00705" length="0.024"/></geometry>
    </collision>
  </link>
  <joint name="LFJ0" type="revolute">
    <parent link="lfmiddle"/>
    <child link="lfdistal"/>
    <origin xyz="0 0 0.025" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.571" effort="0.7245" velocity="3.0"/>
    <dynamics damping="0.1"/>
    <mimic joint="LFJ1" multiplier="1.14" offset="0"/>
  </joint>
  <link name="thbase">
    <inertial>
      <origin xyz="0 0 0"/>
      <mass value="0.01"/>
      <inertia ixx="2.0000e-06" ixy="0" ixz="0" iyy="2.0000e-06" iyz="0" izz="2.0000e-06"/>
    </inertial>
  </link>
  <joint name="THJ4" type="revolute">
    <parent link="palm"/>
    <child link="thbase"/>
    <origin xyz="0.034 -0.009 0.029" rpy="0 0.785 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-1.047" upper="1.047" effort="2.37" velocity="3.0"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="thproximal">
    <inertial>
      <origin xyz="0 0 0.019"/>
      <mass value="0.016"/>
      <inertia ixx="4.8631e-06" ixy="0" ixz="0" iyy="4.8631e-06" iyz="0" izz="1.2673e-06"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.019"/>
      <geometry><capsule radius="0.013" length="0.038"/></geometry>
    </collision>
  </link>
  <joint name="THJ3" type="revolute">
    <parent link="thbase"/>
    <child link="thproximal"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.222" effort="1.45" velocity="3.0"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="thhub">
    <inertial>
      <origin xyz="0 0 0"/>
      <mass value="0.002"/>
      <inertia ixx="1.0000e-06" ixy="0" ixz="0" iyy="1.0000e-06" iyz="0" izz="1.0000e-06"/>
    </inertial>
  </link>
  <joint name="THJ2" type="revolute">
    <parent link="thproximal"/>
    <child link="thhub"/>
    <origin xyz="0 0 0.038" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.209" upper="0.209" effort="0.99" velocity="3.0"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="thmiddle">
    <inertial>
      <origin xyz="0 0 0.016"/>
      <mass value="0.016"/>
      <inertia ixx="3.4626e-06" ixy="0" ixz="0" iyy="3.4626e-06" iyz="0" izz="9.0715e-07"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.016"/>
      <geometry><capsule radius="0.011" length="0.032"/></geometry>
    </collision>
  </link>
  <joint name="THJ1" type="revolute">
    <parent link="thhub"/>
    <child link="thmiddle"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.524" upper="0.524" effort="0.99" velocity="3.0"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="thdistal">
    <inertial>
      <origin xyz="0 0 0.013"/>
      <mass value="0.016"/>
      <inertia ixx="2.3386e-06" ixy="0" ixz="0" iyy="2.3386e-06" iyz="0" izz="6.3102e-07"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.013"/>
      <geometry><capsule radius="0.00918" length="0.026"/></geometry>
    </collision>
  </link>
  <joint name="THJ0" type="revolute">
    <parent link="thmiddle"/>
    <child link="thdistal"/>
    <origin xyz="0 0 0.032" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.571" upper="0" effort="0.81" velocity="3.0"/>
    <dynamics damping="0.1"/>
  </joint>
</robot>
