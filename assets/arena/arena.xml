<!--
  Arena for planar formations: a 24 m x 16 m floor, one directional light without
  shadows (they cost 3-4x per frame on CPU rendering), an overhead and an oblique camera, and
  the role colours (materials role_leader, role_follower, role_attacked).
  Robots are attached to this model by the scene builder (fptfc_mj/sim/model.py).
-->
<mujoco model="arena">
  <!-- fusestatic: the body dm_control.mjcf makes for each attached robot (a frame at the
       origin without joints) is merged into the world, so that MuJoCo's kinematics visits
       each robot's moving bodies only: mj_step of the 1000-robot swarm 13% cheaper, the
       paper's nine robots 7% (docs/benchmarks.md), with every state bit-identical. -->
  <compiler fusestatic="true"/>
  <option timestep="0.001" integrator="implicitfast"/>

  <visual>
    <global offwidth="1920" offheight="1080"/>
    <quality shadowsize="0"/>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.35 0.35 0.35" specular="0 0 0"/>
    <map znear="0.01"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" width="256" height="256"
             rgb1="0.93 0.93 0.91" rgb2="0.86 0.86 0.84" mark="edge" markrgb="0.75 0.75 0.73"/>
    <material name="floor" texture="grid" texrepeat="24 16" texuniform="false"/>
    <!-- Role and attack colours, by name: the scene builder paints each robot's body with
         role_leader or role_follower; the video reads all three from model.xml. -->
    <material name="role_leader" rgba="0.95 0.68 0.10 1"/>
    <material name="role_follower" rgba="0.20 0.45 0.85 1"/>
    <material name="role_attacked" rgba="0.90 0.15 0.15 1"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0 0 10" dir="0 0 -1" directional="true" castshadow="false"
           diffuse="0.5 0.5 0.5"/>
    <geom name="floor" type="plane" size="12 8 0.1" material="floor" contype="1"
          conaffinity="1"/>
    <camera name="overhead" pos="0 0 7.2" xyaxes="1 0 0 0 1 0" fovy="45"/>
    <camera name="oblique" pos="0 -7.5 5.5" xyaxes="1 0 0 0 0.6 0.8" fovy="45"/>
  </worldbody>
</mujoco>
