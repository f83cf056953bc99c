<!-- msol's point mass for point-bandits (src/envs/point_bandits.h): a 1 kg ball in the plane, pushed along x and
     y by two motors (force up to 1 N each, ctrl in [-1, 1]); viscous joint damping caps its speed near 1 m/s.
     No gravity and no contacts: the plane is open, as in the discrete Moving Bandits. -->
<mujoco model="msol-point-mass">
  <option timestep="0.02" gravity="0 0 0" integrator="Euler"/>
  <!-- No contacts, limits or equalities: no constraint rows. MuJoCo's defaults (500 rows, 100 contacts) cost
       3.2 MB of memory per environment; these 0.1 MB. An overflow stops the run with an error (mujoco_env.cpp). -->
  <size njmax="10" nconmax="5"/>
  <default>
    <joint type="slide" damping="1" limited="false"/>
    <motor gear="1" ctrllimited="true" ctrlrange="-1 1"/>
  </default>
  <worldbody>
    <body name="point" pos="0 0 0">
      <joint name="x" axis="1 0 0"/>
      <joint name="y" axis="0 1 0"/>
      <geom name="ball" type="sphere" size="0.05" mass="1" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="fx" joint="x"/>
    <motor name="fy" joint="y"/>
  </actuator>
</mujoco>
