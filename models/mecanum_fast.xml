<!--
  Mecanum service-robot chassis for mecanum-sim (MuJoCo >= 4.0.1): the FAST variant
  (variant="fast", scene_fast.xml), for sweeps, training and throughput.

  Four 10-inch (0.254 m) Mecanum wheels at alpha = 45, 135, -135, -45 deg around
  the reference point P (the chassis body origin), l = 0.291 m, axles along chassis y.
  Each wheel carries 8 passive rollers at 45 deg to the axle in the X arrangement
  (driven direction at every contact is tangential to the circle around P).
  A roller is one body on a passive hinge; its barrel is a chain of 5 spheres whose
  outer points lie on the wheel's 0.127 m rolling cylinder, spaced so the hull is
  near-round (0.32 mm ripple). Rollers collide with the floor only.
  Physics: 4 ms timestep, sparse Jacobian, contact time constant 8 ms (= 2 steps).
  It is 2.4x cheaper per simulated second than the default chassis (mecanum.xml:
  10 rollers, 2 ms) and passes the open-loop checks, but its closed-loop tracking
  statistics differ from the default's: do not compare its tracking numbers with
  the paper or with the default's. How every number was chosen: models/README.md.
-->
<mujoco model="mecanum fast">
  <compiler angle="degree" autolimits="true"/>

  <option timestep="0.004" integrator="implicitfast" jacobian="sparse"/>

  <default>
    <default class="mecanum">
      <geom contype="0" conaffinity="0"/>
      <default class="visual">
        <geom group="2" contype="0" conaffinity="0" density="0"/>
      </default>
      <default class="collision">
        <geom group="3" contype="0" conaffinity="1"/>
      </default>
      <default class="wheel">
        <joint type="hinge" axis="0 1 0" damping="0.05" armature="0.002" frictionloss="0.02"/>
        <default class="hub_visual">
          <geom type="cylinder" size="0.085 0.03" zaxis="0 1 0" rgba="0.25 0.25 0.28 1" group="2" contype="0" conaffinity="0" density="0"/>
        </default>
      </default>
      <default class="roller">
        <joint type="hinge" axis="0 0 1" damping="0.0002" armature="1e-5"/>
        <default class="roller_visual">
          <geom type="ellipsoid" size="0.023 0.023 0.058" rgba="0.1 0.1 0.1 1" group="2" contype="0" conaffinity="0" density="0"/>
        </default>
        <default class="roller_collision">
          <geom type="sphere" group="3" contype="0" conaffinity="1" condim="3" friction="1.0 0.005 0.0001" solref="0.008 1" density="0"/>
        </default>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="chassis" pos="0 0 0.1275" childclass="mecanum">
      <freejoint name="chassis"/>
      <inertial pos="0 0 0.06" mass="32" diaginertia="0.62 1.02 1.45"/>
      <site name="P" pos="0 0 0" size="0.01" rgba="1 0 0 1" group="2"/>
      <!-- IMU at P, axes along the chassis's (mecanum_sim.physics.robot.SensorIndex reads it). -->
      <site name="imu" pos="0 0 0" size="0.012" rgba="0 0.6 1 1" group="2"/>
      <geom name="chassis_visual" class="visual" type="box" size="0.30 0.14 0.06" pos="0 0 0.06" rgba="0.75 0.78 0.82 1"/>
      <geom name="chassis_collision" class="collision" type="box" size="0.30 0.14 0.06" pos="0 0 0.06"/>
      <geom name="heading_marker" class="visual" type="box" size="0.05 0.02 0.005" pos="0.22 0 0.125" rgba="0.9 0.2 0.2 1"/>
      <body name="wheel_fl" pos="0.205768 0.205768 0" childclass="wheel">
        <joint name="wheel_fl"/>
        <inertial pos="0 0 0" mass="1.6" diaginertia="0.0037 0.0065 0.0037"/>
        <geom name="hub_fl" class="hub_visual"/>
        <replicate count="8" euler="0 45 0" sep="_">
          <body name="roller_fl" pos="0 0 -0.102" zaxis="1 -1 0" childclass="roller">
            <joint name="roller_fl"/>
            <inertial pos="0 0 0" mass="0.075" diaginertia="7.125e-5 7.125e-5 1.875e-5"/>
            <geom name="roller_fl_visual" class="roller_visual"/>
            <geom name="roller_fl_c0" class="roller_collision" pos="0 0 -0.0471" size="0.0197"/>
            <geom name="roller_fl_c1" class="roller_collision" pos="0 0 -0.0231" size="0.0237"/>
            <geom name="roller_fl_c2" class="roller_collision" pos="0 0 0" size="0.025"/>
            <geom name="roller_fl_c3" class="roller_collision" pos="0 0 0.0231" size="0.0237"/>
            <geom name="roller_fl_c4" class="roller_collision" pos="0 0 0.0471" size="0.0197"/>
          </body>
        </replicate>
      </body>
      <body name="wheel_rl" pos="-0.205768 0.205768 0" childclass="wheel">
        <joint name="wheel_rl"/>
        <inertial pos="0 0 0" mass="1.6" diaginertia="0.0037 0.0065 0.0037"/>
        <geom name="hub_rl" class="hub_visual"/>
        <replicate count="8" euler="0 45 0" sep="_">
          <body name="roller_rl" pos="0 0 -0.102" zaxis="1 1 0" childclass="roller">
            <joint name="roller_rl"/>
            <inertial pos="0 0 0" mass="0.075" diaginertia="7.125e-5 7.125e-5 1.875e-5"/>
            <geom name="roller_rl_visual" class="roller_visual"/>
            <geom name="roller_rl_c0" class="roller_collision" pos="0 0 -0.0471" size="0.0197"/>
            <geom name="roller_rl_c1" class="roller_collision" pos="0 0 -0.0231" size="0.0237"/>
            <geom name="roller_rl_c2" class="roller_collision" pos="0 0 0" size="0.025"/>
            <geom name="roller_rl_c3" class="roller_collision" pos="0 0 0.0231" size="0.0237"/>
            <geom name="roller_rl_c4" class="roller_collision" pos="0 0 0.0471" size="0.0197"/>
          </body>
        </replicate>
      </body>
      <body name="wheel_rr" pos="-0.205768 -0.205768 0" childclass="wheel">
        <joint name="wheel_rr"/>
        <inertial pos="0 0 0" mass="1.6" diaginertia="0.0037 0.0065 0.0037"/>
        <geom name="hub_rr" class="hub_visual"/>
        <replicate count="8" euler="0 45 0" sep="_">
          <body name="roller_rr" pos="0 0 -0.102" zaxis="1 -1 0" childclass="roller">
            <joint name="roller_rr"/>
            <inertial pos="0 0 0" mass="0.075" diaginertia="7.125e-5 7.125e-5 1.875e-5"/>
            <geom name="roller_rr_visual" class="roller_visual"/>
            <geom name="roller_rr_c0" class="roller_collision" pos="0 0 -0.0471" size="0.0197"/>
            <geom name="roller_rr_c1" class="roller_collision" pos="0 0 -0.0231" size="0.0237"/>
            <geom name="roller_rr_c2" class="roller_collision" pos="0 0 0" size="0.025"/>
            <geom name="roller_rr_c3" class="roller_collision" pos="0 0 0.0231" size="0.0237"/>
            <geom name="roller_rr_c4" class="roller_collision" pos="0 0 0.0471" size="0.0197"/>
          </body>
        </replicate>
      </body>
      <body name="wheel_fr" pos="0.205768 -0.205768 0" childclass="wheel">
        <joint name="wheel_fr"/>
        <inertial pos="0 0 0" mass="1.6" diaginertia="0.0037 0.0065 0.0037"/>
        <geom name="hub_fr" class="hub_visual"/>
        <replicate count="8" euler="0 45 0" sep="_">
          <body name="roller_fr" pos="0 0 -0.102" zaxis="1 1 0" childclass="roller">
            <joint name="roller_fr"/>
            <inertial pos="0 0 0" mass="0.075" diaginertia="7.125e-5 7.125e-5 1.875e-5"/>
            <geom name="roller_fr_visual" class="roller_visual"/>
            <geom name="roller_fr_c0" class="roller_collision" pos="0 0 -0.0471" size="0.0197"/>
            <geom name="roller_fr_c1" class="roller_collision" pos="0 0 -0.0231" size="0.0237"/>
            <geom name="roller_fr_c2" class="roller_collision" pos="0 0 0" size="0.025"/>
            <geom name="roller_fr_c3" class="roller_collision" pos="0 0 0.0231" size="0.0237"/>
            <geom name="roller_fr_c4" class="roller_collision" pos="0 0 0.0471" size="0.0197"/>
          </body>
        </replicate>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- Velocity servos: torque = kv (ctrl - wheel speed), limited to the motor's peak torque. -->
    <velocity name="wheel_fl" joint="wheel_fl" kv="30" ctrlrange="-7 7" forcerange="-15 15"/>
    <velocity name="wheel_rl" joint="wheel_rl" kv="30" ctrlrange="-7 7" forcerange="-15 15"/>
    <velocity name="wheel_rr" joint="wheel_rr" kv="30" ctrlrange="-7 7" forcerange="-15 15"/>
    <velocity name="wheel_fr" joint="wheel_fr" kv="30" ctrlrange="-7 7" forcerange="-15 15"/>
  </actuator>

  <sensor>
    <jointvel name="wheel_fl_speed" joint="wheel_fl"/>
    <jointvel name="wheel_rl_speed" joint="wheel_rl"/>
    <jointvel name="wheel_rr_speed" joint="wheel_rr"/>
    <jointvel name="wheel_fr_speed" joint="wheel_fr"/>
    <framepos name="P_pos" objtype="site" objname="P"/>
    <framequat name="P_quat" objtype="site" objname="P"/>
    <jointpos name="wheel_fl_angle" joint="wheel_fl"/>
    <jointpos name="wheel_rl_angle" joint="wheel_rl"/>
    <jointpos name="wheel_rr_angle" joint="wheel_rr"/>
    <jointpos name="wheel_fr_angle" joint="wheel_fr"/>
    <gyro name="imu_gyro" site="imu"/>
    <accelerometer name="imu_accel" site="imu"/>
  </sensor>
</mujoco>
