<!--
  Four-wheel mobile platform of Lin & Yang (Automatica 2008), Fig. 1 and Table 1.
  Passive swivel casters at the front, torque-driven rear wheels (differential drive).
  Where each number comes from: models/README.md. Numbers from Table 1 are checked against
  wmr_sim.params.RobotParams by tests/test_model.py.

  Frames: the chassis body frame has its origin at P (rear-axle midpoint, at axle height),
  x forward, y to the left (left wheel at +b), z up.
-->
<mujoco model="wmr">
  <compiler angle="radian" autolimits="true"/>

  <!-- impratio 10: frictional contact rows stiffer than normal ones, so the rolling wheels creep less. -->
  <option timestep="0.002" integrator="implicitfast" impratio="10"/>

  <default>
    <default class="wmr">
      <!-- Geoms are visual unless their class says otherwise; explicit <inertial> elements carry all mass. -->
      <geom contype="0" conaffinity="0" group="2" density="0"/>
      <default class="collision">
        <!-- Collide with the floor only (floor: contype 1, conaffinity 1). -->
        <geom contype="2" conaffinity="1" group="3" density="0"/>
      </default>
      <default class="rear_wheel">
        <!-- Wheel-bearing damping and Coulomb friction (frictionloss): part of F in eq. (1). -->
        <joint type="hinge" axis="0 1 0" damping="0.02" frictionloss="0.05"/>
        <default class="rear_wheel_collision">
          <!-- A sphere, not a cylinder: a cylinder-on-plane contact spreads across the tread and scrubs
               when turning (docs/design.md §3). condim 3: no torsional friction at the contact. -->
          <geom type="sphere" size="0.125" contype="2" conaffinity="1" group="3"/>
        </default>
        <default class="rear_wheel_visual">
          <geom type="cylinder" size="0.125 0.025" euler="1.5707963 0 0"
                rgba="0.15 0.15 0.15 1"/>
        </default>
      </default>
      <default class="caster">
        <default class="caster_swivel">
          <joint type="hinge" axis="0 0 1" damping="0.01"/>
        </default>
        <default class="caster_wheel">
          <joint type="hinge" axis="0 1 0" damping="0.001"/>
        </default>
        <default class="caster_collision">
          <geom type="sphere" size="0.05" contype="2" conaffinity="1" group="3"/>
        </default>
        <default class="caster_visual">
          <geom type="cylinder" size="0.05 0.015" euler="1.5707963 0 0"
                rgba="0.3 0.3 0.3 1"/>
        </default>
      </default>
      <default class="motor">
        <!-- Torque actuators [N m], saturating at +-40 N m (docs/design.md §2). -->
        <motor gear="1" ctrlrange="-40 40" ctrllimited="true"/>
      </default>
    </default>
  </default>

  <worldbody>
    <!-- Chassis frame origin at P, at axle height r = 0.125 m above the floor. -->
    <body name="chassis" pos="0 0 0.125" childclass="wmr">
      <freejoint name="root"/>
      <!-- Body mass mc minus the two casters (2 x 0.5 kg), CoM and yaw inertia chosen so that the body
           together with its casters has mass mc = 110 kg, CoM d = 0.1 m ahead of P and yaw inertia
           Ic = 1.057 kg m^2 about that CoM (models/README.md). -->
      <inertial pos="0.096092 0 0.000550" mass="109" diaginertia="0.9 1.2 0.832855"/>
      <site name="P" pos="0 0 0" size="0.02" rgba="1 0.2 0.2 1" group="1"/>
      <geom name="chassis_visual" type="box" pos="0.25 0 0.17" size="0.4 0.22 0.09" rgba="0.2 0.45 0.75 1"/>
      <geom name="chassis_collision" class="collision" type="box" pos="0.25 0 0.17" size="0.4 0.22 0.09"/>

      <body name="left_wheel" pos="0 0.265 0">
        <joint name="left_wheel" class="rear_wheel"/>
        <!-- mw = 5 kg; spin inertia Iw about y, diameter inertia Im about x and z (Table 1). -->
        <inertial pos="0 0 0" mass="5" diaginertia="0.002 0.004 0.002"/>
        <geom name="left_wheel_collision" class="rear_wheel_collision"/>
        <geom name="left_wheel_visual" class="rear_wheel_visual"/>
      </body>
      <body name="right_wheel" pos="0 -0.265 0">
        <joint name="right_wheel" class="rear_wheel"/>
        <inertial pos="0 0 0" mass="5" diaginertia="0.002 0.004 0.002"/>
        <geom name="right_wheel_collision" class="rear_wheel_collision"/>
        <geom name="right_wheel_visual" class="rear_wheel_visual"/>
      </body>

      <!-- Passive swivel casters: a fork that swivels about z, carrying a wheel 0.04 m behind the
           swivel axis (trail), radius 0.05 m. 0.2 kg fork + 0.3 kg wheel each. -->
      <body name="left_caster" pos="0.55 0.2 0">
        <joint name="left_caster_swivel" class="caster_swivel"/>
        <inertial pos="0 0 -0.0375" mass="0.2" diaginertia="0.0002 0.0002 0.0001"/>
        <geom name="left_caster_fork_visual" type="box" pos="-0.02 0 -0.03" size="0.03 0.02 0.035"
              rgba="0.6 0.6 0.6 1"/>
        <body name="left_caster_wheel" pos="-0.04 0 -0.075">
          <joint name="left_caster_wheel" class="caster_wheel"/>
          <inertial pos="0 0 0" mass="0.3" diaginertia="0.00021 0.000375 0.00021"/>
          <geom name="left_caster_wheel_collision" class="caster_collision"/>
          <geom name="left_caster_wheel_visual" class="caster_visual"/>
        </body>
      </body>
      <body name="right_caster" pos="0.55 -0.2 0">
        <joint name="right_caster_swivel" class="caster_swivel"/>
        <inertial pos="0 0 -0.0375" mass="0.2" diaginertia="0.0002 0.0002 0.0001"/>
        <geom name="right_caster_fork_visual" type="box" pos="-0.02 0 -0.03" size="0.03 0.02 0.035"
              rgba="0.6 0.6 0.6 1"/>
        <body name="right_caster_wheel" pos="-0.04 0 -0.075">
          <joint name="right_caster_wheel" class="caster_wheel"/>
          <inertial pos="0 0 0" mass="0.3" diaginertia="0.00021 0.000375 0.00021"/>
          <geom name="right_caster_wheel_collision" class="caster_collision"/>
          <geom name="right_caster_wheel_visual" class="caster_visual"/>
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
