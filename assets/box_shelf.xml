<!--
  impact-lfd: two planar end effectors, a box, the floor and a shelf.

  The thesis's plane (x right, y up) is MuJoCo's x-z plane; the thesis's y is
  MuJoCo's z.  Every body sits at the world origin so that each slide joint's
  qpos is the world coordinate itself:
      qpos = [x_b, z_b, theta_b, x_1, z_1, x_2, z_2]  (thesis order, Table 4-2).
  The box hinge turns about -y, so that a positive theta_b is counter-clockwise
  in the thesis's (x, y) plane as seen by the "side" camera (which looks along +y).

  Masses, sizes, the shelf position and all contact parameters written here
  are placeholders: impact_lfd.model.build_model() overwrites them from
  impact_lfd.params (Appendix B) through mujoco.MjSpec. Contacts come only from
  the explicit <pair> elements: the end effectors touch only the box.
-->
<mujoco model="impact_lfd_box_shelf">
  <compiler angle="radian" autolimits="true" inertiafromgeom="true"/>

  <option timestep="0.001" integrator="implicitfast" cone="elliptic" impratio="10000"
          gravity="0 0 -9.81" noslip_iterations="0"/>

  <visual>
    <global offwidth="1280" offheight="720" azimuth="90" elevation="0"/>
    <map force="0.004" znear="0.01"/>
    <scale contactwidth="0.04" contactheight="0.01" forcewidth="0.015" framelength="0.1"/>
    <rgba contactpoint="1 0.2 0.2 1" contactforce="0.9 0.1 0.9 1"/>
  </visual>

  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.95 0.97 1" rgb2="0.75 0.82 0.9"
             width="64" height="384"/>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.92 0.92 0.92" rgb2="0.82 0.82 0.82"
             width="256" height="256" mark="edge" markrgb="0.7 0.7 0.7"/>
    <material name="floor" texture="grid" texrepeat="20 4" reflectance="0"/>
    <material name="shelf" rgba="0.55 0.42 0.3 1"/>
    <material name="box" rgba="0.95 0.65 0.15 1"/>
    <material name="ee1" rgba="0.15 0.35 0.85 1"/>
    <material name="ee2" rgba="0.1 0.65 0.35 1"/>
  </asset>

  <default>
    <default class="scene">
      <geom contype="0" conaffinity="0" group="0"/>
      <default class="surface">
        <geom type="box"/>
      </default>
    </default>
    <default class="payload">
      <joint damping="0" armature="0" frictionloss="0" limited="false"/>
      <geom type="box" contype="0" conaffinity="0" group="1"/>
      <site type="sphere" size="0.004" rgba="0 0 0 1" group="4"/>
    </default>
    <default class="end_effector">
      <joint type="slide" damping="0" armature="0" frictionloss="0" limited="false"/>
      <geom type="sphere" size="0.01" contype="0" conaffinity="0" group="2"/>
      <site type="sphere" size="0.003" rgba="1 1 1 1" group="4"/>
      <motor gear="1" ctrllimited="false"/>
    </default>
  </default>

  <worldbody>
    <light name="key" pos="0.5 -2 3" dir="0 0.6 -1" directional="true" diffuse="0.8 0.8 0.8"/>
    <camera name="side" mode="fixed" projection="orthographic" pos="0.75 -3 1.0016"
            xyaxes="1 0 0 0 0.1392 0.9903" fovy="1.32"/>

    <geom name="floor" class="scene" type="plane" size="3 0.5 0.05" material="floor"/>
    <!-- shelf: left edge at x_shelf, top at y_shelf (set by build_model) -->
    <geom name="shelf" class="surface" pos="1.0 0 0.5" size="0.3 0.25 0.5" material="shelf"/>

    <body name="box" pos="0 0 0">
      <joint name="box_x" class="payload" type="slide" axis="1 0 0"/>
      <joint name="box_z" class="payload" type="slide" axis="0 0 1"/>
      <joint name="box_theta" class="payload" type="hinge" axis="0 -1 0"/>
      <geom name="box" class="payload" size="0.05 0.05 0.05" mass="1" material="box"/>
      <site name="box_cg" class="payload" pos="0 0 0"/>
      <site name="corner_left" class="payload" pos="-0.05 0 -0.05"/>
      <site name="corner_right" class="payload" pos="0.05 0 -0.05"/>
    </body>

    <!-- end effector 1 (left): the sphere's rightmost point is the joint point p_1 -->
    <body name="ee1" pos="0 0 0">
      <joint name="ee1_x" class="end_effector" axis="1 0 0"/>
      <joint name="ee1_z" class="end_effector" axis="0 0 1"/>
      <geom name="ee1" class="end_effector" pos="-0.01 0 0" mass="1" material="ee1"/>
      <site name="ee1_tip" class="end_effector" pos="0 0 0"/>
    </body>

    <!-- end effector 2 (right): the sphere's leftmost point is the joint point p_2 -->
    <body name="ee2" pos="0 0 0">
      <joint name="ee2_x" class="end_effector" axis="1 0 0"/>
      <joint name="ee2_z" class="end_effector" axis="0 0 1"/>
      <geom name="ee2" class="end_effector" pos="0.01 0 0" mass="1" material="ee2"/>
      <site name="ee2_tip" class="end_effector" pos="0 0 0"/>
    </body>
  </worldbody>

  <contact>
    <!-- solref/solimp/friction are derived from (k_ccm, c_ccm, mu_w) by build_model -->
    <pair name="box_floor" geom1="floor" geom2="box" condim="3"/>
    <pair name="box_shelf" geom1="shelf" geom2="box" condim="3"/>
    <pair name="ee1_box" geom1="ee1" geom2="box" condim="3"/>
    <pair name="ee2_box" geom1="ee2" geom2="box" condim="3"/>
  </contact>

  <actuator>
    <motor name="u_1x" class="end_effector" joint="ee1_x"/>
    <motor name="u_1y" class="end_effector" joint="ee1_z"/>
    <motor name="u_2x" class="end_effector" joint="ee2_x"/>
    <motor name="u_2y" class="end_effector" joint="ee2_z"/>
  </actuator>

  <keyframe>
    <!-- box resting on the floor at x = 0.4, end effectors 0.2 m to either side -->
    <key name="home" qpos="0.4 0.05 0  0.15 0.05  0.65 0.05"/>
  </keyframe>
</mujoco>
