<!--
  Tosser: a one-armed "hand" tosses a capsule towards two baskets.

  Written for dempref after the description of the DemPref paper's tosser
  (Biyik et al.).  Units: metres, seconds,
  radians, kilograms (geom densities default to 1000 kg/m^3).

  Coordinates: the throw goes towards -y, z is up, the hand tilts about x.
  Joint order (qpos): hand_lift, hand_tilt, capsule_z, capsule_y, capsule_roll.
-->
<mujoco model="dempref_tosser">
  <compiler angle="radian" autolimits="true"/>

  <!-- 2 ms physics step; the features are defined on 1000 such steps. -->
  <option timestep="0.002"/>

  <default>
    <joint damping="1"/>
    <geom condim="3" margin="0.001" solref="0.02 1" solimp="0.8 0.8 0.01" rgba="0.8 0.6 0.4 1"/>
    <motor ctrlrange="-1 1" gear="35"/>
    <default class="basket">
      <geom type="capsule" size="0.02" condim="1" contype="1" conaffinity="1"/>
    </default>
  </default>

  <visual>
    <global offwidth="1280" offheight="960"/>
    <quality shadowsize="2048"/>
  </visual>

  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.4 0.6 0.8" rgb2="0 0 0"
             width="128" height="128"/>
    <texture name="checker" type="2d" builtin="checker" rgb1="0.2 0.3 0.4" rgb2="0.1 0.15 0.2"
             width="512" height="512"/>
    <material name="ground" texture="checker" texrepeat="6 12" reflectance="0.2"/>
  </asset>

  <worldbody>
    <light name="top" pos="0 -1 4" dir="0 0.15 -1" diffuse="0.8 0.8 0.8" specular="0.3 0.3 0.3"/>
    <!-- Side view: from -x, looking along +x; the throw goes to the right of the image. -->
    <camera name="side" pos="-2.2 -0.75 0.6" xyaxes="0 -1 0 0 0 1" fovy="40"/>

    <geom name="floor" type="plane" pos="0 -1 0" size="1.5 3 0.1" material="ground"/>
    <!-- Fixed mast the hand slides along (0 .. 1 m high); visual only, so that the wrist,
         which sits on the mast's axis, slides freely. -->
    <geom name="mast" type="capsule" fromto="0 0 0 0 0 1" size="0.02" rgba="0.73 0.4 0.4 1"
          contype="0" conaffinity="0"/>

    <!-- The hand: a wrist at 0.7 m that slides vertically and tilts about x; a sloping
         palm ends in a short flat lip on which the capsule rests. -->
    <body name="hand">
      <joint name="hand_lift" type="slide" axis="0 0 1" pos="0 0 0.7" range="-0.6 0.25"
             damping="10"/>
      <joint name="hand_tilt" type="hinge" axis="1 0 0" pos="0 0 0.7" range="-1.57 0.8"/>
      <geom name="palm" type="capsule" fromto="0 0 0.7  0 -0.1 0.6" size="0.02"/>
      <geom name="lip" type="capsule" fromto="0 -0.1 0.6  0 -0.15 0.6" size="0.02"/>
    </body>

    <!-- The capsule moves in the y-z plane: two slides and a roll about x, all unlimited. -->
    <body name="capsule" pos="0 -0.08 1">
      <joint name="capsule_z" type="slide" axis="0 0 1" limited="false" damping="0.01"/>
      <joint name="capsule_y" type="slide" axis="0 1 0" limited="false" damping="0.01"/>
      <joint name="capsule_roll" type="hinge" axis="1 0 0" limited="false" damping="0.01"/>
      <geom name="capsule" type="capsule" size="0.05 0.075" rgba="0.9 0.75 0.2 1"/>
    </body>

    <!-- Two V-shaped baskets on the floor, centred at y = -1 and y = -1.5. -->
    <body name="basket_near" pos="0 -1 0">
      <geom class="basket" pos="0 -0.1 0.12" size="0.02 0.1" euler="0.2 0 0" rgba="1 0.4 0.4 1"/>
      <geom class="basket" pos="0 0.1 0.12" size="0.02 0.1" euler="-0.2 0 0" rgba="1 0.4 0.4 1"/>
      <geom class="basket" pos="0 0 0.02" size="0.02 0.08" euler="1.5708 0 0" rgba="1 0.4 0.4 1"/>
    </body>
    <body name="basket_far" pos="0 -1.5 0">
      <geom class="basket" pos="0 -0.1 0.12" size="0.02 0.1" euler="0.2 0 0" rgba="0.4 1 0.4 1"/>
      <geom class="basket" pos="0 0.1 0.12" size="0.02 0.1" euler="-0.2 0 0" rgba="0.4 1 0.4 1"/>
      <geom class="basket" pos="0 0 0.02" size="0.02 0.08" euler="1.5708 0 0" rgba="0.4 1 0.4 1"/>
    </body>
  </worldbody>

  <actuator>
    <motor name="lift" joint="hand_lift"/>
    <motor name="tilt" joint="hand_tilt"/>
  </actuator>
</mujoco>
