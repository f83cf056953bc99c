<!-- msol's ant for ant-movement and ant-bandits (src/envs/ant.h): a ball torso on a free joint and four legs at
     45, 135, 225 and 315 degrees, each a thigh on a hip hinge (about the vertical) and a shin on an ankle hinge
     (about the horizontal axis across the leg; the shin points 45 degrees down at 0, positive angles bend it further). Eight motors, ctrl in [-1, 1].
     Written for msol; the joint order (hip, ankle per leg, legs in angle order) is what the family reads. -->
<mujoco model="msol-ant">
  <compiler angle="degree"/>
  <option timestep="0.01" integrator="Euler"/>
  <!-- At most 21 constraint rows and 4 contacts in 300k steps of random torques; MuJoCo's defaults (500 rows,
       100 contacts) cost 3.3 MB of memory per environment. An overflow stops the run with an error. -->
  <size njmax="200" nconmax="50"/>
  <default>
    <joint type="hinge" limited="true" damping="0.5" armature="0.02"/>
    <geom type="capsule" size="0.05" density="400" friction="1 0.05 0.05" condim="3"/>
    <motor gear="40" ctrllimited="true" ctrlrange="-1 1"/>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="50 50 0.1" density="0"/>
    <body name="torso" pos="0 0 0.36">
      <freejoint name="root"/>
      <geom name="torso" type="sphere" size="0.2"/>
      <body name="thigh1" pos="0.14 0.14 0"><joint name="hip1" axis="0 0 1" range="-35 35"/>
        <geom fromto="0 0 0 0.2 0.2 0"/>
        <body name="shin1" pos="0.2 0.2 0"><joint name="ankle1" axis="-1 1 0" range="-10 40"/>
          <geom fromto="0 0 0 0.2 0.2 -0.28"/></body></body>
      <body name="thigh2" pos="-0.14 0.14 0"><joint name="hip2" axis="0 0 1" range="-35 35"/>
        <geom fromto="0 0 0 -0.2 0.2 0"/>
        <body name="shin2" pos="-0.2 0.2 0"><joint name="ankle2" axis="-1 -1 0" range="-10 40"/>
          <geom fromto="0 0 0 -0.2 0.2 -0.28"/></body></body>
      <body name="thigh3" pos="-0.14 -0.14 0"><joint name="hip3" axis="0 0 1" range="-35 35"/>
        <geom fromto="0 0 0 -0.2 -0.2 0"/>
        <body name="shin3" pos="-0.2 -0.2 0"><joint name="ankle3" axis="1 -1 0" range="-10 40"/>
          <geom fromto="0 0 0 -0.2 -0.2 -0.28"/></body></body>
      <body name="thigh4" pos="0.14 -0.14 0"><joint name="hip4" axis="0 0 1" range="-35 35"/>
        <geom fromto="0 0 0 0.2 -0.2 0"/>
        <body name="shin4" pos="0.2 -0.2 0"><joint name="ankle4" axis="1 1 0" range="-10 40"/>
          <geom fromto="0 0 0 0.2 -0.2 -0.28"/></body></body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="hip1"/> <motor joint="ankle1"/> <motor joint="hip2"/> <motor joint="ankle2"/>
    <motor joint="hip3"/> <motor joint="ankle3"/> <motor joint="hip4"/> <motor joint="ankle4"/>
  </actuator>
</mujoco>
