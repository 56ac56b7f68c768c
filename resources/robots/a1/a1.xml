<!--
  Unitree A1 quadruped, primitive collision shapes only (no meshes).

  Kinematics, masses, centres of mass and inertias: Unitree's A1 URDF as converted in
  MuJoCo Menagerie (unitree_a1/a1.xml, BSD-3-Clause), via legged_thermal REFERENCE.md section 1.
  See README.md next to this file for the provenance of every number and the approximations.

  Conventions: x forward, y left, z up. Joint zero = leg straight down. Joint order everywhere
  in legged_thermal: FR, FL, RR, RL x (hip, thigh, calf).

  Motor limits (Unitree A1 motor): 33.5 Nm peak torque at every joint, 21 rad/s peak speed,
  gear ratio about 9.1. The torque limit is recorded on each joint as actuatorfrcrange (it only
  clamps MuJoCo actuators; legged_thermal applies clipped PD torques as generalized forces).
  MuJoCo has no joint speed limit; 21 rad/s is documentation only.

  Collision: only the shapes that may touch the ground collide (trunk box, thigh capsules,
  foot spheres). Collider geoms have contype=1 conaffinity=0, so they never collide with each
  other but do collide with a floor that has conaffinity=1 (MuJoCo's default). Colliders have
  priority=1 so that their friction, condim and solref (not the floor's) are used in contacts.
  Calf capsules and hip cylinders are visual only (class "visual", contype=conaffinity=0).
-->
<mujoco model="a1">
  <compiler angle="radian" autolimits="true"/>

  <!-- Matches the Newton backend: implicitfast integrator, pyramidal cone, 5 ms step. -->
  <option timestep="0.005" integrator="implicitfast" cone="pyramidal"/>

  <default>
    <default class="a1">
      <!-- damping: small passive joint damping [Nms/rad]; armature: reflected rotor inertia
           [kg m^2] (A1 rotor ~1e-4 kg m^2 x gear 9.1^2 ~ 0.01). -->
      <joint type="hinge" axis="0 1 0" damping="0.01" armature="0.01" actuatorfrcrange="-33.5 33.5"/>
      <default class="abduction">
        <joint axis="1 0 0" range="-0.802851 0.802851"/>
      </default>
      <default class="hip">
        <joint range="-1.0472 4.18879"/>
      </default>
      <default class="knee">
        <joint range="-2.69653 -0.916298"/>
      </default>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" rgba="0.2 0.2 0.2 1"/>
      </default>
      <default class="collision">
        <geom contype="1" conaffinity="0" group="3" condim="3" priority="1" friction="0.8 0.005 0.0001"
            solref="0.02 1" solimp="0.9 0.95 0.001 0.5 2" rgba="0.8 0.3 0.3 1"/>
        <default class="thigh">
          <geom type="capsule" size="0.015" fromto="0 0 -0.02 0 0 -0.2"/>
        </default>
        <default class="foot">
          <geom type="sphere" size="0.02" pos="0 0 -0.2"/>
        </default>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="trunk" pos="0 0 0.35" childclass="a1">
      <freejoint name="root"/>
      <inertial mass="4.713" pos="0 0.0041 -0.0005"
          fullinertia="0.0158533 0.0377999 0.0456542 -3.66e-05 -6.11e-05 -2.75e-05"/>
      <geom name="trunk" class="collision" type="box" size="0.125 0.04 0.057"/>

      <body name="FR_hip" pos="0.183 -0.047 0">
        <inertial mass="0.696" pos="-0.003311 -0.000635 3.1e-05"
            quat="0.507528 0.506268 0.491507 0.494499" diaginertia="0.000807752 0.00055293 0.000468983"/>
        <joint name="FR_hip" class="abduction"/>
        <geom class="visual" type="cylinder" size="0.04 0.04" quat="1 1 0 0" pos="0 -0.055 0"/>
        <body name="FR_thigh" pos="0 -0.08505 0">
          <inertial mass="1.013" pos="-0.003237 0.022327 -0.027326"
              quat="0.999125 -0.00256393 -0.0409531 -0.00806091" diaginertia="0.00555739 0.00513936 0.00133944"/>
          <joint name="FR_thigh" class="hip"/>
          <geom name="FR_thigh" class="thigh"/>
          <body name="FR_calf" pos="0 0 -0.2">
            <inertial mass="0.226" pos="0.00472659 0 -0.131975"
                quat="0.706886 0.017653 0.017653 0.706886" diaginertia="0.00340344 0.00339393 3.54834e-05"/>
            <joint name="FR_calf" class="knee"/>
            <geom class="visual" type="capsule" size="0.01" fromto="0 0 0 0 0 -0.2"/>
            <geom name="FR_foot" class="foot"/>
          </body>
        </body>
      </body>

      <body name="FL_hip" pos="0.183 0.047 0">
        <inertial mass="0.696" pos="-0.003311 0.000635 3.1e-05"
            quat="0.494499 0.491507 0.506268 0.507528" diaginertia="0.000807752 0.00055293 0.000468983"/>
        <joint name="FL_hip" class="abduction"/>
        <geom class="visual" type="cylinder" size="0.04 0.04" quat="1 1 0 0" pos="0 0.055 0"/>
        <body name="FL_thigh" pos="0 0.08505 0">
          <inertial mass="1.013" pos="-0.003237 -0.022327 -0.027326"
              quat="0.999125 0.00256393 -0.0409531 0.00806091" diaginertia="0.00555739 0.00513936 0.00133944"/>
          <joint name="FL_thigh" class="hip"/>
          <geom name="FL_thigh" class="thigh"/>
          <body name="FL_calf" pos="0 0 -0.2">
            <inertial mass="0.226" pos="0.00472659 0 -0.131975"
                quat="0.706886 0.017653 0.017653 0.706886" diaginertia="0.00340344 0.00339393 3.54834e-05"/>
            <joint name="FL_calf" class="knee"/>
            <geom class="visual" type="capsule" size="0.01" fromto="0 0 0 0 0 -0.2"/>
            <geom name="FL_foot" class="foot"/>
          </body>
        </body>
      </body>

      <body name="RR_hip" pos="-0.183 -0.047 0">
        <inertial mass="0.696" pos="0.003311 -0.000635 3.1e-05"
            quat="0.491507 0.494499 0.507528 0.506268" diaginertia="0.000807752 0.00055293 0.000468983"/>
        <joint name="RR_hip" class="abduction"/>
        <geom class="visual" type="cylinder" size="0.04 0.04" quat="1 1 0 0" pos="0 -0.055 0"/>
        <body name="RR_thigh" pos="0 -0.08505 0">
          <inertial mass="1.013" pos="-0.003237 0.022327 -0.027326"
              quat="0.999125 -0.00256393 -0.0409531 -0.00806091" diaginertia="0.00555739 0.00513936 0.00133944"/>
          <joint name="RR_thigh" class="hip"/>
          <geom name="RR_thigh" class="thigh"/>
          <body name="RR_calf" pos="0 0 -0.2">
            <inertial mass="0.226" pos="0.00472659 0 -0.131975"
                quat="0.706886 0.017653 0.017653 0.706886" diaginertia="0.00340344 0.00339393 3.54834e-05"/>
            <joint name="RR_calf" class="knee"/>
            <geom class="visual" type="capsule" size="0.01" fromto="0 0 0 0 0 -0.2"/>
            <geom name="RR_foot" class="foot"/>
          </body>
        </body>
      </body>

      <body name="RL_hip" pos="-0.183 0.047 0">
        <inertial mass="0.696" pos="0.003311 0.000635 3.1e-05"
            quat="0.506268 0.507528 0.494499 0.491507" diaginertia="0.000807752 0.00055293 0.000468983"/>
        <joint name="RL_hip" class="abduction"/>
        <geom class="visual" type="cylinder" size="0.04 0.04" quat="1 1 0 0" pos="0 0.055 0"/>
        <body name="RL_thigh" pos="0 0.08505 0">
          <inertial mass="1.013" pos="-0.003237 -0.022327 -0.027326"
              quat="0.999125 0.00256393 -0.0409531 0.00806091" diaginertia="0.00555739 0.00513936 0.00133944"/>
          <joint name="RL_thigh" class="hip"/>
          <geom name="RL_thigh" class="thigh"/>
          <body name="RL_calf" pos="0 0 -0.2">
            <inertial mass="0.226" pos="0.00472659 0 -0.131975"
                quat="0.706886 0.017653 0.017653 0.706886" diaginertia="0.00340344 0.00339393 3.54834e-05"/>
            <joint name="RL_calf" class="knee"/>
            <geom class="visual" type="capsule" size="0.01" fromto="0 0 0 0 0 -0.2"/>
            <geom name="RL_foot" class="foot"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
