<mujoco model="three_link_mjcf">
  <!--
    A planar three-link arm in MuJoCo MJCF, written for pinftc (its MJCF example and tests).
    Explicit <inertial> elements (MuJoCo and Pinocchio then agree on the dynamics); joint
    damping and armature as a motor would have them: pinftc maps armature (Pinocchio's ABA
    includes it) and leaves damping off unless MuJoCoPlant(damping="model") asks for it.
  -->
  <compiler angle="radian" autolimits="true"/>
  <option gravity="0 0 -9.81"/>
  <worldbody>
    <geom name="base" type="cylinder" pos="0 0 -0.03" size="0.06 0.02" rgba="0.2 0.2 0.2 1"/>
    <body name="link1" pos="0 0 0.05">
      <joint name="shoulder" type="hinge" axis="0 1 0" range="-3 3" damping="0.4" armature="0.01"/>
      <inertial pos="0.25 0 0" mass="2.0" diaginertia="0.002 0.045 0.045"/>
      <geom name="link1_geom" type="capsule" fromto="0 0 0 0.5 0 0" size="0.03" rgba="0.6 0.6 0.65 1"/>
      <body name="link2" pos="0.5 0 0">
        <joint name="elbow" type="hinge" axis="0 1 0" range="-2.8 2.8" damping="0.3" armature="0.01"/>
        <inertial pos="0.2 0 0" mass="1.2" diaginertia="0.001 0.018 0.018"/>
        <geom name="link2_geom" type="capsule" fromto="0 0 0 0.4 0 0" size="0.025" rgba="0.6 0.6 0.65 1"/>
        <body name="link3" pos="0.4 0 0">
          <joint name="wrist" type="hinge" axis="0 1 0" range="-2.5 2.5" damping="0.2" armature="0.005"/>
          <inertial pos="0.1 0 0" mass="0.5" diaginertia="0.0004 0.002 0.002"/>
          <geom name="link3_geom" type="box" pos="0.1 0 0" size="0.1 0.02 0.02" rgba="0.15 0.35 0.8 1"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="shoulder" joint="shoulder" ctrlrange="-60 60"/>
    <motor name="elbow" joint="elbow" ctrlrange="-30 30"/>
    <motor name="wrist" joint="wrist" ctrlrange="-10 10"/>
  </actuator>
</mujoco>
