<!--
  A second robot: a small indoor two-wheel differential-drive research platform of the Pioneer 3-DX class
  (two torque-driven wheels, ONE passive swivel caster), built with the structure and names of models/wmr.xml
  so that wmr_sim.plant loads it unchanged. Where each number comes from (sourced from the Pioneer 3-DX's
  published specs, or chosen): models/README.md, section "A second robot: models/p3dx/".

  Frames as in models/wmr.xml: the chassis body frame has its origin at P (drive-axle midpoint, at axle
  height r = 0.0975 m), x toward the caster (the robot's "forward" here, as the paper's robot drives with its
  casters ahead), y to the left (left wheel at +b), z up.
-->
<mujoco model="p3dx">
  <compiler angle="radian" autolimits="true"/>

  <!-- As models/wmr.xml: 2 ms, implicitfast; impratio 10 so the driven wheels do not creep. -->
  <option timestep="0.002" integrator="implicitfast" impratio="10"/>

  <default>
    <default class="p3dx">
      <!-- Geoms are visual unless their class says otherwise; explicit <inertial> elements carry all mass. -->
      <geom contype="0" conaffinity="0" group="2" density="0"/>
      <default class="collision">
        <!-- Collide with the floor only (floor: contype 1, conaffinity 1). -->
        <geom contype="2" conaffinity="1" group="3" density="0"/>
      </default>
      <default class="drive_wheel">
        <!-- Bearing + gearbox damping and Coulomb friction (frictionloss): part of F in eq. (1). The plant writes
             PlantConfig's values over these; configs/p3dx.toml sets the same numbers. -->
        <joint type="hinge" axis="0 1 0" damping="0.002" frictionloss="0.01"/>
        <default class="drive_wheel_collision">
          <!-- A sphere of radius r (195 mm tyre), not a cylinder (see models/wmr.xml). -->
          <geom type="sphere" size="0.0975" contype="2" conaffinity="1" group="3"/>
        </default>
        <default class="drive_wheel_visual">
          <geom type="cylinder" size="0.0975 0.02375" euler="1.5707963 0 0" rgba="0.1 0.1 0.1 1"/>
        </default>
      </default>
      <default class="caster">
        <default class="caster_swivel">
          <joint type="hinge" axis="0 0 1" damping="0.001"/>
        </default>
        <default class="caster_wheel">
          <joint type="hinge" axis="0 1 0" damping="0.0001"/>
        </default>
        <default class="caster_collision">
          <geom type="sphere" size="0.0375" contype="2" conaffinity="1" group="3"/>
        </default>
        <default class="caster_visual">
          <geom type="cylinder" size="0.0375 0.01" euler="1.5707963 0 0" rgba="0.3 0.3 0.3 1"/>
        </default>
      </default>
      <default class="motor">
        <!-- Torque actuators [N m], saturating at +-1.2 N m per wheel (below the 1.67 N m at which the caster
             lifts: models/README.md). [plant] torque_limit overrides this; configs/p3dx.toml sets 1.2. -->
        <motor gear="1" ctrlrange="-1.2 1.2" ctrllimited="true"/>
      </default>
    </default>
  </default>

  <worldbody>
    <!-- Chassis frame origin at P, at axle height r = 0.0975 m above the floor. -->
    <body name="chassis" pos="0 0 0.0975" childclass="p3dx">
      <freejoint name="root"/>
      <!-- Body mass mc minus the caster (0.25 kg), CoM and yaw inertia chosen so that the body together with its
           caster has mass mc = 8 kg, CoM d = 0.05 m ahead of P and h = 0.02 m above the axle, and yaw inertia
           Ic = 0.15 kg m^2 about that CoM (models/README.md). -->
      <inertial pos="0.046065 0 0.022194" mass="7.75" diaginertia="0.065 0.13 0.146027"/>
      <site name="P" pos="0 0 0" size="0.015" rgba="1 0.2 0.2 1" group="1"/>
      <!-- 455 mm long, 0.04 m floor clearance to 237 mm high; between the wheels (0.28 m wide). -->
      <geom name="chassis_visual" type="box" pos="0.045 0 0.041" size="0.2275 0.14 0.0985" rgba="0.75 0.15 0.1 1"/>
      <geom name="chassis_collision" class="collision" type="box" pos="0.045 0 0.041" size="0.2275 0.14 0.0985"/>

      <body name="left_wheel" pos="0 0.1665 0">
        <joint name="left_wheel" class="drive_wheel"/>
        <!-- mw = 0.5 kg; spin inertia Iw about y, diameter inertia Im about x and z (a uniform disc). -->
        <inertial pos="0 0 0" mass="0.5" diaginertia="0.0013 0.0024 0.0013"/>
        <geom name="left_wheel_collision" class="drive_wheel_collision"/>
        <geom name="left_wheel_visual" class="drive_wheel_visual"/>
      </body>
      <body name="right_wheel" pos="0 -0.1665 0">
        <joint name="right_wheel" class="drive_wheel"/>
        <inertial pos="0 0 0" mass="0.5" diaginertia="0.0013 0.0024 0.0013"/>
        <geom name="right_wheel_collision" class="drive_wheel_collision"/>
        <geom name="right_wheel_visual" class="drive_wheel_visual"/>
      </body>

      <!-- One passive swivel caster on the centre line: a fork that swivels about z, carrying a 75 mm wheel 0.03 m
           behind the swivel axis (trail), 0.1 kg fork + 0.15 kg wheel. -->
      <body name="caster" pos="0.19 0 0">
        <joint name="caster_swivel" class="caster_swivel"/>
        <inertial pos="0 0 -0.03" mass="0.1" diaginertia="0.00003 0.00003 0.00002"/>
        <geom name="caster_fork_visual" type="box" pos="-0.015 0 -0.025" size="0.022 0.016 0.028"
              rgba="0.6 0.6 0.6 1"/>
        <body name="caster_wheel" pos="-0.03 0 -0.06">
          <joint name="caster_wheel" class="caster_wheel"/>
          <inertial pos="0 0 0" mass="0.15" diaginertia="0.0000577 0.000105 0.0000577"/>
          <geom name="caster_wheel_collision" class="caster_collision"/>
          <geom name="caster_wheel_visual" class="caster_visual"/>
        </body>
      </body>

      <!-- Payload: massless by default; a study sets its mass and position (wmr_sim.plant). -->
      <body name="payload" pos="0.1 0 0.2">
        <inertial pos="0 0 0" mass="0" diaginertia="0 0 0"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- A positive torque drives its wheel forward (rotation about +y rolls the wheel toward +x). -->
    <motor name="left_motor" class="motor" joint="left_wheel"/>
    <motor name="right_motor" class="motor" joint="right_wheel"/>
  </actuator>
</mujoco>
