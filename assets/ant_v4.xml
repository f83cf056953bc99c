<!-- The standard quadruped that MuJoCo benchmarks report on (Gymnasium's Ant-v4, after Schulman et al.'s GAE
     paper), written for msol from its published numbers (docs/ENVIRONMENTS.md, "ant"): a sphere torso of radius
     0.25 on a free joint at height 0.75; four legs at 45, 135, 225 and 315 degrees, each a fixed hip segment
     (0.2, 0.2) welded to the torso, a thigh (0.2, 0.2) on a hip hinge about the vertical (+-30 degrees) and a
     shin (0.4, 0.4) on an ankle hinge across the leg (30..70 degrees on the first and fourth legs, -70..-30 on
     the second and third); capsules of radius 0.08, density 5 (0.91 kg in all); every hinge with armature 1
     and damping 1; 8 motors of gear 150, controls in [-1, 1], in the published order (leg 4 first); RK4 at
     0.01 s. The legs touch the floor but not each other (conaffinity 0), with a contact margin of 0.01.
     The joint order (hip, ankle per leg, legs 1-4) is what envs/standard_ant.cpp reads. -->
<mujoco model="msol-ant-v4">
  <compiler angle="degree" inertiafromgeom="true"/>
  <option timestep="0.01" integrator="RK4"/>
  <!-- Sized from the contacts this model makes (envs/standard_ant.h); an overflow stops the run with an error. -->
  <size njmax="300" nconmax="60"/>
  <default>
    <joint type="hinge" limited="true" armature="1" damping="1"/>
    <geom type="capsule" size="0.08" density="5" friction="1 0.5 0.5" margin="0.01" condim="3" conaffinity="0"/>
    <motor gear="150" ctrllimited="true" ctrlrange="-1 1"/>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="40 40 40" conaffinity="1" condim="3"/>
    <body name="torso" pos="0 0 0.75">
      <joint name="root" type="free" limited="false" armature="0" damping="0" margin="0.01"/>
      <geom name="torso_geom" type="sphere" size="0.25"/>
      <body name="leg1" pos="0 0 0">
        <geom name="hip1_geom" fromto="0 0 0 0.2 0.2 0"/>
        <body name="thigh1" pos="0.2 0.2 0">
          <joint name="hip_1" axis="0 0 1" range="-30 30"/>
          <geom name="thigh1_geom" fromto="0 0 0 0.2 0.2 0"/>
          <body name="shin1" pos="0.2 0.2 0">
            <joint name="ankle_1" axis="-1 1 0" range="30 70"/>
            <geom name="shin1_geom" fromto="0 0 0 0.4 0.4 0"/>
          </body>
        </body>
      </body>
      <body name="leg2" pos="0 0 0">
        <geom name="hip2_geom" fromto="0 0 0 -0.2 0.2 0"/>
        <body name="thigh2" pos="-0.2 0.2 0">
          <joint name="hip_2" axis="0 0 1" range="-30 30"/>
          <geom name="thigh2_geom" fromto="0 0 0 -0.2 0.2 0"/>
          <body name="shin2" pos="-0.2 0.2 0">
            <joint name="ankle_2" axis="1 1 0" range="-70 -30"/>
            <geom name="shin2_geom" fromto="0 0 0 -0.4 0.4 0"/>
          </body>
        </body>
      </body>
      <body name="leg3" pos="0 0 0">
        <geom name="hip3_geom" fromto="0 0 0 -0.2 -0.2 0"/>
        <body name="thigh3" pos="-0.2 -0.2 0">
          <joint name="hip_3" axis="0 0 1" range="-30 30"/>
          <geom name="thigh3_geom" fromto="0 0 0 -0.2 -0.2 0"/>
          <body name="shin3" pos="-0.2 -0.2 0">
            <joint name="ankle_3" axis="-1 1 0" range="-70 -30"/>
            <geom name="shin3_geom" fromto="0 0 0 -0.4 -0.4 0"/>
          </body>
        </body>
      </body>
      <body name="leg4" pos="0 0 0">
        <geom name="hip4_geom" fromto="0 0 0 0.2 -0.2 0"/>
        <body name="thigh4" pos="0.2 -0.2 0">
          <joint name="hip_4" axis="0 0 1" range="-30 30"/>
          <geom name="thigh4_geom" fromto="0 0 0 0.2 -0.2 0"/>
          <body name="shin4" pos="0.2 -0.2 0">
            <joint name="ankle_4" axis="1 1 0" range="30 70"/>
            <geom name="shin4_geom" fromto="0 0 0 0.4 -0.4 0"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="hip_4"/> <motor joint="ankle_4"/> <motor joint="hip_1"/> <motor joint="ankle_1"/>
    <motor joint="hip_2"/> <motor joint="ankle_2"/> <motor joint="hip_3"/> <motor joint="ankle_3"/>
  </actuator>
</mujoco>
