<!-- Scene for the second robot (models/p3dx/robot.xml): the floor, slip patch and light of models/scene.xml, with
     the same contact settings (floor priority 1, condim 3, solref 0.004 1); includes the robot. -->
<mujoco model="p3dx scene">
  <include file="robot.xml"/>

  <statistic center="0.05 0 0.1" extent="1"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="120" elevation="-20"/>
  </visual>

  <asset>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3"
             markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5" reflectance="0.2"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0 0 3" dir="0 0 -1" directional="true"/>
    <!-- Floor contact as models/scene.xml: priority 1 (the floor's friction and condim decide every wheel
         contact; PlantConfig.floor_friction sets it), condim 3 (sliding friction only), solref 0.004 1
         (time constant 2 x timestep, critical damping). -->
    <geom name="floor" type="plane" size="0 0 0.05" material="groundplane" contype="1" conaffinity="1"
          priority="1" friction="1 0.005 0.0001" condim="3" solref="0.004 1"/>
    <!-- A low-friction patch for fault studies (PlantConfig.slip_patch): parked far away until a study places it. -->
    <geom name="slip_patch" type="box" pos="1000 1000 -0.0495" size="0.01 0.01 0.05" rgba="0.8 0.3 0.2 0.5"
          contype="1" conaffinity="1" priority="2" friction="0.1 0.005 0.0001" condim="3" solref="0.004 1"/>
  </worldbody>
</mujoco>
