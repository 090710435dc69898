<!--
  Planar omni base: a 1 kg cylinder on two slide joints (x, y), no heading.

  The actuators realise one axis of the paper's follower dynamics (4.1)

      ds0/dt = s1 + r1(s),    ds1/dt = r2(s) + mu + omega

  as a stiff velocity servo that drives the slide joint's velocity to s1 + r1:

    cmd_<axis>    integrator, ctrl = mu + omega (the attacked command channel);
                  force = kv * act - kv * qvel      (its activation integrates mu + omega)
    bias2_<axis>  integrator, ctrl = r2(s);  force = kv * act   (activation integrates r2)
    bias1_<axis>  no dynamics, ctrl = r1(s); force = kv * ctrl  (the position-channel drift)

  Summed on the joint: force = kv * (s1 + r1(s) - qvel), with s1 = act(cmd) + act(bias2).
  kv (gainprm / biasprm) is set by the scene builder from the scenario; the value here is
  the default for mass 1 kg. Contacts are off by default (the ideal paper plant).
-->
<mujoco model="omni_base">
  <default>
    <default class="omni_base">
      <joint type="slide" limited="false" damping="0" armature="0" frictionloss="0"/>
      <geom contype="0" conaffinity="0" group="1"/>
      <general ctrllimited="false" forcelimited="false"/>
      <default class="servo">
        <general dyntype="integrator" gaintype="fixed" gainprm="10000" biastype="affine"
                 biasprm="0 0 -10000" actlimited="false"/>
      </default>
      <default class="bias_integrator">
        <general dyntype="integrator" gaintype="fixed" gainprm="10000" biastype="none"
                 actlimited="false"/>
      </default>
      <default class="bias_direct">
        <general dyntype="none" gaintype="fixed" gainprm="10000" biastype="none"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="body" rgba="0.20 0.45 0.85 1"/>
    <material name="top" rgba="0.95 0.95 0.95 1"/>
  </asset>

  <worldbody>
    <body name="base" childclass="omni_base" pos="0 0 0.05">
      <joint name="x" axis="1 0 0"/>
      <joint name="y" axis="0 1 0"/>
      <geom name="chassis" type="cylinder" size="0.1 0.04" mass="1" material="body"/>
      <geom name="marker" type="cylinder" size="0.05 0.002" pos="0 0 0.042" mass="0"
            material="top"/>
      <site name="center" pos="0 0 0" size="0.01"/>
    </body>
  </worldbody>

  <actuator>
    <general name="cmd_x" class="servo" joint="x"/>
    <general name="bias2_x" class="bias_integrator" joint="x"/>
    <general name="bias1_x" class="bias_direct" joint="x"/>
    <general name="cmd_y" class="servo" joint="y"/>
    <general name="bias2_y" class="bias_integrator" joint="y"/>
    <general name="bias1_y" class="bias_direct" joint="y"/>
  </actuator>

  <sensor>
    <framepos name="position" objtype="site" objname="center"/>
  </sensor>
</mujoco>
