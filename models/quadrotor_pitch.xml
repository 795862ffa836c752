<!--
  Quadrotor pitch axis for smcone: the plant of the paper's eq. (33)/(36).

  State map (see docs/mujoco.md and smcone/mujoco_model.py):
    x1 = qpos[x]      x2 = qvel[x]      x3 = qpos[pitch]      x4 = qvel[pitch]
    x5 = (act[thrust_rear] - act[thrust_front]) / 2
  ctrl_rear = a_c + (u + d), ctrl_front = a_c - (u + d), thrust = K_m * act,
  act' = omega (ctrl - act) (MuJoCo filterexact, tau = 1/omega), so
  x5' = omega ((u + d) - x5) and pitch torque = l K_m (act_rear - act_front) = 2 K_m l x5.

  Parameters (SI): l = 0.3 m, Iyy = 0.6 kg m^2, K_m = 80 N per unit activation,
  omega = 35 rad/s (tau = 1/35 s), g = 9.8 m/s^2, mass = 1.0 kg.
  Physics step 0.25 ms: the 1 ms control period is 4 steps.
-->
<mujoco model="quadrotor_pitch">
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.00025" integrator="Euler" gravity="0 0 -9.8" density="0" viscosity="0"/>

  <visual>
    <global offwidth="640" offheight="480"/>
  </visual>

  <default>
    <geom contype="0" conaffinity="0" group="1"/>
    <joint damping="0" armature="0" frictionloss="0" limited="false"/>
  </default>

  <worldbody>
    <light name="sun" pos="0 0 5" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="20 20 0.05" rgba="0.85 0.85 0.85 1"/>
    <camera name="side" pos="0 -4 1" xyaxes="1 0 0 0 0 1" mode="trackcom"/>

    <body name="quadrotor" pos="0 0 0">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="z" type="slide" axis="0 0 1"/>
      <joint name="pitch" type="hinge" axis="0 1 0"/>
      <!-- explicit inertia: only mass and Iyy act (the joints allow x, z and pitch) -->
      <inertial pos="0 0 0" mass="1.0" diaginertia="0.6 0.6 1.1"/>

      <geom name="hull" type="box" size="0.08 0.08 0.03" rgba="0.2 0.2 0.25 1"/>
      <geom name="arm_x" type="box" size="0.3 0.012 0.008" rgba="0.3 0.3 0.3 1"/>
      <geom name="arm_y" type="box" size="0.012 0.3 0.008" rgba="0.3 0.3 0.3 1"/>
      <geom name="rotor_front_disc" type="cylinder" pos="0.3 0 0.02" size="0.1 0.004"
            rgba="0.85 0.2 0.2 0.6"/>
      <geom name="rotor_rear_disc" type="cylinder" pos="-0.3 0 0.02" size="0.1 0.004"
            rgba="0.2 0.4 0.85 0.6"/>
      <geom name="rotor_left_disc" type="cylinder" pos="0 0.3 0.02" size="0.1 0.004"
            rgba="0.5 0.5 0.5 0.6"/>
      <geom name="rotor_right_disc" type="cylinder" pos="0 -0.3 0.02" size="0.1 0.004"
            rgba="0.5 0.5 0.5 0.6"/>

      <!-- thrust application points, +l (front) and -l (rear) along body x -->
      <site name="rotor_front" pos="0.3 0 0" size="0.01"/>
      <site name="rotor_rear" pos="-0.3 0 0" size="0.01"/>
    </body>
  </worldbody>

  <actuator>
    <!-- thrust = 80 * act along the site's (= body) z axis; act' = (ctrl - act) / tau,
         integrated exactly (filterexact); actearly: the force of a step uses the activation
         at the end of that step (no one-step delay). Unlimited ctrl/act: the paper's gains
         command differential activations of order 100 (thrust of order 1e4 N), and
         negative thrust must be allowed for the rotor pair to realise eq. (33). -->
    <general name="thrust_front" site="rotor_front" gear="0 0 1 0 0 0"
             dyntype="filterexact" dynprm="0.028571428571428571"
             gaintype="fixed" gainprm="80" biastype="none"
             ctrllimited="false" actlimited="false" forcelimited="false" actearly="true"/>
    <general name="thrust_rear" site="rotor_rear" gear="0 0 1 0 0 0"
             dyntype="filterexact" dynprm="0.028571428571428571"
             gaintype="fixed" gainprm="80" biastype="none"
             ctrllimited="false" actlimited="false" forcelimited="false" actearly="true"/>
  </actuator>

  <keyframe>
    <!-- hover at z = 1 m: each rotor carries m g / 2 = 4.9 N, act = 4.9 / 80 -->
    <key name="hover" qpos="0 1 0" qvel="0 0 0" act="0.06125 0.06125" ctrl="0.06125 0.06125"/>
  </keyframe>
</mujoco>
