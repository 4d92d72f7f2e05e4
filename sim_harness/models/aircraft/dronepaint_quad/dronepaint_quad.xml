<?xml version="1.0"?>
<!--
  DronePaint quadrotor for JSBSim: a 1 kg X-frame quad (arm 0.17 m) whose four rotors are
  external forces and whose rotor drag torque is an external moment, all set every step by
  sim_harness.dynamics.jsbsim_backend (mixer + attitude controller). Linear drag is applied as
  three LOCAL-frame external forces (north, east, down) from the velocity relative to the air.

  Frames (JSBSim): locations are in the structural frame, x aft, y right, z up, here in metres
  with the CG at the origin. BODY-frame directions are body axes (x forward, y right, z down):
  rotor thrust points along -z body. Magnitudes are in lbf (force) and lbf*ft (moment).
-->
<fdm_config name="dronepaint_quad" version="2.0" release="BETA">
  <fileheader>
    <author>DronePaint</author>
    <description>Quadrotor driven by external rotor forces for sim_harness</description>
  </fileheader>

  <metrics>
    <wingarea unit="M2">0.05</wingarea>
    <wingspan unit="M">0.34</wingspan>
    <chord unit="M">0.15</chord>
    <location name="AERORP" unit="M"><x>0</x><y>0</y><z>0</z></location>
    <location name="EYEPOINT" unit="M"><x>0</x><y>0</y><z>0</z></location>
    <location name="VRP" unit="M"><x>0</x><y>0</y><z>0</z></location>
  </metrics>

  <mass_balance>
    <ixx unit="KG*M2">0.012</ixx>
    <iyy unit="KG*M2">0.012</iyy>
    <izz unit="KG*M2">0.022</izz>
    <emptywt unit="KG">1.0</emptywt>
    <location name="CG" unit="M"><x>0</x><y>0</y><z>0</z></location>
  </mass_balance>

  <ground_reactions>
    <!-- four landing legs 0.1 m below the CG -->
    <contact type="STRUCTURE" name="LEG_FR">
      <location unit="M"><x>-0.12</x><y>0.12</y><z>-0.1</z></location>
      <static_friction>0.8</static_friction><dynamic_friction>0.5</dynamic_friction>
      <spring_coeff unit="N/M">2000</spring_coeff><damping_coeff unit="N/M/SEC">60</damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="LEG_FL">
      <location unit="M"><x>-0.12</x><y>-0.12</y><z>-0.1</z></location>
      <static_friction>0.8</static_friction><dynamic_friction>0.5</dynamic_friction>
      <spring_coeff unit="N/M">2000</spring_coeff><damping_coeff unit="N/M/SEC">60</damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="LEG_RL">
      <location unit="M"><x>0.12</x><y>-0.12</y><z>-0.1</z></location>
      <static_friction>0.8</static_friction><dynamic_friction>0.5</dynamic_friction>
      <spring_coeff unit="N/M">2000</spring_coeff><damping_coeff unit="N/M/SEC">60</damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="LEG_RR">
      <location unit="M"><x>0.12</x><y>0.12</y><z>-0.1</z></location>
      <static_friction>0.8</static_friction><dynamic_friction>0.5</dynamic_friction>
      <spring_coeff unit="N/M">2000</spring_coeff><damping_coeff unit="N/M/SEC">60</damping_coeff>
    </contact>
  </ground_reactions>

  <propulsion/>

  <aerodynamics>
    <!-- no aerodynamic coefficients: drag is an external force (see the header) -->
    <axis name="DRAG">
      <function name="aero/coefficient/CD0"><value>0</value></function>
    </axis>
    <axis name="ROLL">
      <function name="aero/coefficient/Cl0"><value>0</value></function>
    </axis>
    <axis name="PITCH">
      <function name="aero/coefficient/Cm0"><value>0</value></function>
    </axis>
    <axis name="YAW">
      <function name="aero/coefficient/Cn0"><value>0</value></function>
    </axis>
  </aerodynamics>

  <external_reactions>
    <!-- rotors: front-right (CCW), rear-left (CCW), front-left (CW), rear-right (CW);
         structural x aft: front rotors have negative x -->
    <force name="rotor_fr" frame="BODY">
      <location unit="M"><x>-0.12</x><y>0.12</y><z>0</z></location>
      <direction><x>0</x><y>0</y><z>-1</z></direction>
    </force>
    <force name="rotor_rl" frame="BODY">
      <location unit="M"><x>0.12</x><y>-0.12</y><z>0</z></location>
      <direction><x>0</x><y>0</y><z>-1</z></direction>
    </force>
    <force name="rotor_fl" frame="BODY">
      <location unit="M"><x>-0.12</x><y>-0.12</y><z>0</z></location>
      <direction><x>0</x><y>0</y><z>-1</z></direction>
    </force>
    <force name="rotor_rr" frame="BODY">
      <location unit="M"><x>0.12</x><y>0.12</y><z>0</z></location>
      <direction><x>0</x><y>0</y><z>-1</z></direction>
    </force>
    <moment name="rotor_torque" frame="BODY">
      <direction><x>0</x><y>0</y><z>1</z></direction>
    </moment>
    <force name="drag_n" frame="LOCAL">
      <location unit="M"><x>0</x><y>0</y><z>0</z></location>
      <direction><x>1</x><y>0</y><z>0</z></direction>
    </force>
    <force name="drag_e" frame="LOCAL">
      <location unit="M"><x>0</x><y>0</y><z>0</z></location>
      <direction><x>0</x><y>1</y><z>0</z></direction>
    </force>
    <force name="drag_d" frame="LOCAL">
      <location unit="M"><x>0</x><y>0</y><z>0</z></location>
      <direction><x>0</x><y>0</y><z>1</z></direction>
    </force>
  </external_reactions>
</fdm_config>
