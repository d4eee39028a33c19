<!-- darlei's fixed four-legged creature: a sphere torso (radius 0.1 m) and four legs of two
     capsules (thigh, shin), each joint a hinge motor. It follows the creature MJCF conventions
     (free-jointed root body whose pos z is the initial torso height, floor plane "floor", one
     motor per hinge named like its joint, feet = the shins, each with a "B/foot" site and
     "B/force" / "B/torque" sensors). Used by tests, by "bring your own body" and as a learning
     benchmark. At rest (all joints 0) it stands on its four shins. -->
<mujoco model="quadruped">
  <compiler angle="degree"/>
  <option timestep="0.004166667"/>
  <default>
    <joint type="hinge" damping="1" stiffness="1" armature="1" limited="true"
           solimplimit="0 0.99 0.01"/>
    <geom type="capsule" condim="3" friction="0.7 0.1 0.1" density="600" size="0.04"
          rgba="0.97 0.38 0.06 1"/>
    <motor ctrlrange="-1 1" ctrllimited="true" gear="150"/>
    <site size="0.01" rgba="0 0 1 0.3" group="3"/>
  </default>
  <worldbody>
    <light name="light" pos="0 0 8" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.1" rgba="0.8 0.8 0.8 1" friction="1 0.1 0.1"/>
    <body name="torso" pos="0 0 0.33">
      <freejoint name="root"/>
      <geom name="torso" type="sphere" size="0.1" density="800"/>
      <body name="thigh_fl" pos="0.07 0.07 0">
        <joint name="hip_fl" axis="0 0 1" range="-40 40"/>
        <geom name="thigh_fl" fromto="0 0 0 0.12 0.12 0"/>
        <body name="shin_fl" pos="0.12 0.12 0">
          <joint name="knee_fl" axis="-1 1 0" range="-30 45"/>
          <geom name="shin_fl" fromto="0 0 0 0.06 0.06 -0.24"/>
          <site name="shin_fl/foot" pos="0 0 0"/>
        </body>
      </body>
      <body name="thigh_fr" pos="0.07 -0.07 0">
        <joint name="hip_fr" axis="0 0 1" range="-40 40"/>
        <geom name="thigh_fr" fromto="0 0 0 0.12 -0.12 0"/>
        <body name="shin_fr" pos="0.12 -0.12 0">
          <joint name="knee_fr" axis="1 1 0" range="-30 45"/>
          <geom name="shin_fr" fromto="0 0 0 0.06 -0.06 -0.24"/>
          <site name="shin_fr/foot" pos="0 0 0"/>
        </body>
      </body>
      <body name="thigh_bl" pos="-0.07 0.07 0">
        <joint name="hip_bl" axis="0 0 1" range="-40 40"/>
        <geom name="thigh_bl" fromto="0 0 0 -0.12 0.12 0"/>
        <body name="shin_bl" pos="-0.12 0.12 0">
          <joint name="knee_bl" axis="-1 -1 0" range="-30 45"/>
          <geom name="shin_bl" fromto="0 0 0 -0.06 0.06 -0.24"/>
          <site name="shin_bl/foot" pos="0 0 0"/>
        </body>
      </body>
      <body name="thigh_br" pos="-0.07 -0.07 0">
        <joint name="hip_br" axis="0 0 1" range="-40 40"/>
        <geom name="thigh_br" fromto="0 0 0 -0.12 -0.12 0"/>
        <body name="shin_br" pos="-0.12 -0.12 0">
          <joint name="knee_br" axis="1 -1 0" range="-30 45"/>
          <geom name="shin_br" fromto="0 0 0 -0.06 -0.06 -0.24"/>
          <site name="shin_br/foot" pos="0 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="hip_fl" joint="hip_fl"/>
    <motor name="knee_fl" joint="knee_fl"/>
    <motor name="hip_fr" joint="hip_fr"/>
    <motor name="knee_fr" joint="knee_fr"/>
    <motor name="hip_bl" joint="hip_bl"/>
    <motor name="knee_bl" joint="knee_bl"/>
    <motor name="hip_br" joint="hip_br"/>
    <motor name="knee_br" joint="knee_br"/>
  </actuator>
  <sensor>
    <force name="shin_fl/force" site="shin_fl/foot"/>
    <torque name="shin_fl/torque" site="shin_fl/foot"/>
    <force name="shin_fr/force" site="shin_fr/foot"/>
    <torque name="shin_fr/torque" site="shin_fr/foot"/>
    <force name="shin_bl/force" site="shin_bl/foot"/>
    <torque name="shin_bl/torque" site="shin_bl/foot"/>
    <force name="shin_br/force" site="shin_br/foot"/>
    <torque name="shin_br/torque" site="shin_br/foot"/>
  </sensor>
</mujoco>
