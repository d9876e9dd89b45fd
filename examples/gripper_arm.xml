<mujoco model="gripper_arm">
  <!--
    A three-joint arm with a two-finger gripper, in MuJoCo MJCF, written for pinftc's help
    examples: like many third-party descriptions it is not a serial chain (the fingers fork
    off the hand), so it loads with its fingers locked (the lock-branches option of pinftc
    run and pinftc robots), and its "home" keyframe is the default home posture.
  -->
  <compiler angle="radian" autolimits="true"/>
  <option gravity="0 0 -9.81"/>
  <worldbody>
    <geom name="base" type="cylinder" pos="0 0 -0.03" size="0.06 0.02" rgba="0.2 0.2 0.2 1"/>
    <body name="link1" pos="0 0 0.05">
      <joint name="shoulder" type="hinge" axis="0 1 0" range="-3 3"/>
      <inertial pos="0.25 0 0" mass="2.0" diaginertia="0.002 0.045 0.045"/>
      <geom type="capsule" fromto="0 0 0 0.5 0 0" size="0.03" rgba="0.6 0.6 0.65 1"/>
      <body name="link2" pos="0.5 0 0">
        <joint name="elbow" type="hinge" axis="0 1 0" range="-2.8 2.8"/>
        <inertial pos="0.2 0 0" mass="1.2" diaginertia="0.001 0.018 0.018"/>
        <geom type="capsule" fromto="0 0 0 0.4 0 0" size="0.025" rgba="0.6 0.6 0.65 1"/>
        <body name="hand" pos="0.4 0 0">
          <joint name="wrist" type="hinge" axis="0 1 0" range="-2.5 2.5"/>
          <inertial pos="0.05 0 0" mass="0.5" diaginertia="0.0004 0.001 0.001"/>
          <geom type="box" pos="0.05 0 0" size="0.05 0.04 0.02" rgba="0.15 0.35 0.8 1"/>
          <body name="finger_left" pos="0.1 0.02 0">
            <joint name="finger_left" type="slide" axis="0 1 0" range="0 0.03"/>
            <inertial pos="0.03 0 0" mass="0.05" diaginertia="1e-5 1e-5 1e-5"/>
            <geom type="box" pos="0.03 0 0" size="0.03 0.005 0.01" rgba="0.1 0.1 0.1 1"/>
          </body>
          <body name="finger_right" pos="0.1 -0.02 0">
            <joint name="finger_right" type="slide" axis="0 -1 0" range="0 0.03"/>
            <inertial pos="0.03 0 0" mass="0.05" diaginertia="1e-5 1e-5 1e-5"/>
            <geom type="box" pos="0.03 0 0" size="0.03 0.005 0.01" rgba="0.1 0.1 0.1 1"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="shoulder" ctrlrange="-60 60"/>
    <motor joint="elbow" ctrlrange="-30 30"/>
    <motor joint="wrist" ctrlrange="-10 10"/>
    <motor joint="finger_left" ctrlrange="-5 5"/>
    <motor joint="finger_right" ctrlrange="-5 5"/>
  </actuator>
  <keyframe>
    <key name="home" qpos="0.3 -0.8 0.6 0.01 0.01"/>
  </keyframe>
</mujoco>
