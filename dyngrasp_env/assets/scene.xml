<!--
  dyngrasp scene: table, palm (strategy I) with an optional finger (strategy II), standing object.
  Planar in the x-z plane; hinges about -y so angles are counter-clockwise positive (x right, z up).
  Sizes, masses, frictions and gains here are the nominal values of dyngrasp_env/tasks.py; the
  environment overwrites them from its constructor kwargs before compiling (dyngrasp_env/scene.py).
  Solver settings as measured (docs/environments.md, "Why the scene is as it is"): 1 ms, implicitfast, elliptic cones, impratio 10,
  contact solref 0.005 (MuJoCo's default 0.02 lets the palm sink 10-12 mm into the object).
-->
<mujoco model="dyngrasp">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast" cone="elliptic" impratio="10" gravity="0 0 -9.81"/>
  <size memory="2M"/>

  <visual>
    <global offwidth="640" offheight="480" azimuth="90" elevation="-5"/>
    <quality shadowsize="2048"/>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.6 0.6 0.6"/>
  </visual>

  <default>
    <geom contype="0" conaffinity="0" solref="0.005 1"/>
    <joint damping="0" armature="0"/>
  </default>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.82 0.80 0.76" rgb2="0.74 0.72 0.68" width="256" height="256"/>
    <material name="table" texture="grid" texrepeat="20 6" reflectance="0.05"/>
    <material name="palm" rgba="0.95 0.75 0.15 1"/>
    <material name="finger" rgba="0.90 0.55 0.10 1"/>
    <material name="object" rgba="0.20 0.40 0.85 1"/>
  </asset>

  <worldbody>
    <light name="key" pos="0.3 -1.0 1.2" dir="-0.2 0.8 -0.9" diffuse="0.7 0.7 0.7"/>
    <geom name="table" type="box" size="1.0 0.3 0.02" pos="0 0 -0.02" material="table"/>
    <camera name="side" pos="-0.05 -0.75 0.10" xyaxes="1 0 0 0 0 1"/>

    <body name="palm" pos="0 0 0" gravcomp="1">
      <!-- The palm frame is its leading bottom edge: it pivots there (tasks.py conventions). -->
      <joint name="palm_x" type="slide" axis="1 0 0" range="-1 1"/>
      <joint name="palm_z" type="slide" axis="0 0 1" range="-0.05 0.6"/>
      <joint name="palm_rot" type="hinge" axis="0 -1 0" range="-3.1416 3.1416"/>
      <geom name="palm" type="box" size="0.1 0.04 0.005" pos="0.1 0 0.005" mass="0.5" material="palm"/>
      <site name="palm_edge" pos="0 0 0" size="0.003" rgba="1 0 0 1"/>
      <body name="finger" pos="0.14 0 0.01" gravcomp="1">
        <joint name="finger" type="hinge" axis="0 -1 0" range="-1.6 0.5" damping="0.02"/>
        <geom name="finger_post" type="box" size="0.004 0.01 0.016" pos="0 0 0.016" mass="0.02" material="finger"/>
        <geom name="finger_bar" type="box" size="0.045 0.01 0.004" pos="-0.045 0 0.036" mass="0.03" material="finger"/>
      </body>
    </body>

    <body name="object" pos="0 0 0">
      <!-- Body x is the object's long axis: qpos object_rot = gamma_o, pi/2 is upright. -->
      <joint name="object_x" type="slide" axis="1 0 0"/>
      <joint name="object_z" type="slide" axis="0 0 1"/>
      <joint name="object_rot" type="hinge" axis="0 -1 0"/>
      <geom name="object" type="box" size="0.06 0.025 0.0125" mass="0.3" material="object"/>
    </body>
  </worldbody>

  <contact>
    <pair name="palm_object" geom1="palm" geom2="object" condim="3" friction="0.55 0.55" solref="0.005 1"/>
    <pair name="object_table" geom1="object" geom2="table" condim="3" friction="0.5 0.5" solref="0.005 1"/>
    <pair name="palm_table" geom1="palm" geom2="table" condim="3" friction="0.5 0.5" solref="0.005 1"/>
    <pair name="finger_object" geom1="finger_bar" geom2="object" condim="3" friction="1.0 1.0" solref="0.005 1"/>
    <pair name="finger_post_object" geom1="finger_post" geom2="object" condim="3" friction="1.0 1.0" solref="0.005 1"/>
  </contact>

  <actuator>
    <!-- Velocity interface of an industrial arm: ctrl is the palm velocity reference; an integrating
         position servo (intvelocity) plus a velocity servo track it. ctrl of each pair is the same. -->
    <intvelocity name="palm_x_pos" joint="palm_x" kp="2e4" actrange="-1 1" ctrlrange="-2 2" forcerange="-400 400"/>
    <intvelocity name="palm_z_pos" joint="palm_z" kp="2e4" actrange="-0.05 0.6" ctrlrange="-2 2" forcerange="-400 400"/>
    <intvelocity name="palm_rot_pos" joint="palm_rot" kp="300" actrange="-3.1416 3.1416" ctrlrange="-20 20" forcerange="-40 40"/>
    <velocity name="palm_x_vel" joint="palm_x" kv="300" ctrlrange="-2 2" forcerange="-400 400"/>
    <velocity name="palm_z_vel" joint="palm_z" kv="300" ctrlrange="-2 2" forcerange="-400 400"/>
    <velocity name="palm_rot_vel" joint="palm_rot" kv="6" ctrlrange="-20 20" forcerange="-40 40"/>
    <position name="finger" joint="finger" kp="4" kv="0.1" ctrlrange="-1.5 0.4" forcerange="-1.5 1.5"/>
  </actuator>

  <sensor>
    <!-- Contact monitors: found count, then the net force (global frame), read every substep. -->
    <contact name="palm_object" geom1="palm" geom2="object" data="found force" reduce="netforce" num="1"/>
    <contact name="object_table" geom1="object" geom2="table" data="found force" reduce="netforce" num="1"/>
    <contact name="palm_table" geom1="palm" geom2="table" data="found force" reduce="netforce" num="1"/>
    <contact name="finger_object" geom1="finger_bar" geom2="object" data="found force" reduce="netforce" num="1"/>
  </sensor>
</mujoco>
