<?xml version="1.0"?>
<!--
  delta_pusher: a small fixed-wing delta-wing pusher UAV of the class flown in the seed paper
  (section 3): about 45 kg, 3 m span, cruise 30 to 40 m/s, electric pusher propeller, camera
  nose module. Authored for angprof; every number below is an engineering assumption chosen
  to give the right class of aircraft, not data of any real airframe.

  Mass and geometry
    mass 45 kg (airframe 30 kg, battery 12 kg, payload 3 kg) with the CG at 1.00 m aft of the
    nose; inertia Ixx 6, Iyy 7, Izz 12 kg m^2, Ixz 0.3 kg m^2 (scaled from published small-UAV
    values by mass and span).
    cropped delta wing: span 3.0 m, root chord 1.0 m, tip chord 0.2 m, area 1.8 m^2,
    aspect ratio 5.0, mean aerodynamic chord 0.69 m; wingtip fins with rudders; elevons do
    pitch and roll (their mixing is linear, so pitch and roll deflections are modelled as two
    surfaces, each limited to +-20 deg elevator, +-20 deg aileron, +-25 deg rudder).
    wing loading 245 N/m^2: 1-g stall speed about 20 m/s at sea level (CLmax 1.0).
  Propulsion
    5 kW electric motor driving a 22x16 in two-blade pusher propeller at 1.90 m (on the thrust
    line through the CG, so no thrust pitching moment); cruise at 35 m/s needs about 2.3 kW.
  Aerodynamics (coefficients about the CG; the aero reference point is the CG)
    CL = 0.05 + 4.2 alpha (AR 5 lifting line), CLmax 1.0 at 16 deg; CD = 0.028 + 0.08 CL^2
    (e = 0.8), L/D max about 10; static margin about 11 percent MAC (Cmalpha -0.45);
    damping Cmq -5, Clp -0.45, Cnr -0.10; directional stability Cnbeta 0.06 from the fins;
    dihedral effect Clbeta -0.10 from the sweep (spiral mode stable).
  Sign conventions of the commands (normalised -1..1):
    fcs/elevator-cmd-norm  positive = trailing edge down = nose down
    fcs/aileron-cmd-norm   positive = roll right
    fcs/rudder-cmd-norm    positive = yaw right
    fcs/throttle-cmd-norm  0..1 fraction of the motor power
-->
<fdm_config name="delta_pusher" version="2.0" release="ALPHA"
    xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
    xsi:noNamespaceSchemaLocation="http://jsbsim.sourceforge.net/JSBSim.xsd">
  <fileheader>
    <author> angprof project </author>
    <filecreationdate> 2026-12-13 </filecreationdate>
    <version> 1.0 </version>
    <description> 45 kg, 3 m span delta-wing pusher UAV (assumed data, see the comment above) </description>
  </fileheader>

  <metrics>
    <wingarea unit="M2"> 1.8 </wingarea>
    <wingspan unit="M"> 3.0 </wingspan>
    <chord unit="M"> 0.69 </chord>
    <htailarea unit="M2"> 0.0 </htailarea>
    <htailarm unit="M"> 0.0 </htailarm>
    <vtailarea unit="M2"> 0.12 </vtailarea>
    <vtailarm unit="M"> 0.9 </vtailarm>
    <location name="AERORP" unit="M"> <x> 1.00 </x> <y> 0 </y> <z> 0 </z> </location>
    <location name="EYEPOINT" unit="M"> <x> 0.20 </x> <y> 0 </y> <z> 0.05 </z> </location>
    <location name="VRP" unit="M"> <x> 1.00 </x> <y> 0 </y> <z> 0 </z> </location>
  </metrics>

  <mass_balance>
    <ixx unit="KG*M2"> 6.0 </ixx>
    <iyy unit="KG*M2"> 7.0 </iyy>
    <izz unit="KG*M2"> 12.0 </izz>
    <ixz unit="KG*M2"> 0.3 </ixz>
    <emptywt unit="KG"> 45.0 </emptywt>
    <location name="CG" unit="M"> <x> 1.00 </x> <y> 0 </y> <z> 0 </z> </location>
  </mass_balance>

  <ground_reactions>
    <contact type="BOGEY" name="NOSE">
      <location unit="M"> <x> 0.3 </x> <y> 0.0 </y> <z> -0.35 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <rolling_friction> 0.03 </rolling_friction>
      <spring_coeff unit="N/M"> 8000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 1500 </damping_coeff>
      <max_steer unit="DEG"> 0 </max_steer>
      <brake_group> NONE </brake_group>
      <retractable> 0 </retractable>
    </contact>
    <contact type="BOGEY" name="LEFT_MAIN">
      <location unit="M"> <x> 1.15 </x> <y> -0.4 </y> <z> -0.35 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <rolling_friction> 0.03 </rolling_friction>
      <spring_coeff unit="N/M"> 8000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 1500 </damping_coeff>
      <max_steer unit="DEG"> 0 </max_steer>
      <brake_group> NONE </brake_group>
      <retractable> 0 </retractable>
    </contact>
    <contact type="BOGEY" name="RIGHT_MAIN">
      <location unit="M"> <x> 1.15 </x> <y> 0.4 </y> <z> -0.35 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <rolling_friction> 0.03 </rolling_friction>
      <spring_coeff unit="N/M"> 8000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 1500 </damping_coeff>
      <max_steer unit="DEG"> 0 </max_steer>
      <brake_group> NONE </brake_group>
      <retractable> 0 </retractable>
    </contact>
  </ground_reactions>

  <propulsion>
    <engine file="electric_5kW">
      <thruster file="prop_22x16_pusher">
        <location unit="M"> <x> 1.90 </x> <y> 0 </y> <z> 0 </z> </location>
        <orient unit="DEG"> <roll> 0 </roll> <pitch> 0 </pitch> <yaw> 0 </yaw> </orient>
        <sense> 1 </sense>
        <p_factor> 0.0 </p_factor>
      </thruster>
    </engine>
  </propulsion>

  <flight_control name="delta_pusher FCS">
    <channel name="elevator">
      <aerosurface_scale name="fcs/elevator-scale">
        <input>fcs/elevator-cmd-norm</input>
        <range> <min> -1 </min> <max> 1 </max> </range>
        <gain> 1 </gain>
        <domain> <min> -1 </min> <max> 1 </max> </domain>
        <range> <min> -0.349 </min> <max> 0.349 </max> </range>
        <output>fcs/elevator-pos-rad</output>
      </aerosurface_scale>
    </channel>
    <channel name="aileron">
      <aerosurface_scale name="fcs/aileron-scale">
        <input>fcs/aileron-cmd-norm</input>
        <range> <min> -1 </min> <max> 1 </max> </range>
        <gain> 1 </gain>
        <domain> <min> -1 </min> <max> 1 </max> </domain>
        <range> <min> -0.349 </min> <max> 0.349 </max> </range>
        <output>fcs/left-aileron-pos-rad</output>
      </aerosurface_scale>
    </channel>
    <channel name="rudder">
      <aerosurface_scale name="fcs/rudder-scale">
        <input>fcs/rudder-cmd-norm</input>
        <range> <min> -1 </min> <max> 1 </max> </range>
        <gain> 1 </gain>
        <domain> <min> -1 </min> <max> 1 </max> </domain>
        <range> <min> -0.436 </min> <max> 0.436 </max> </range>
        <output>fcs/rudder-pos-rad</output>
      </aerosurface_scale>
    </channel>
  </flight_control>

  <aerodynamics>
    <axis name="LIFT">
      <function name="aero/force/lift_alpha">
        <description>CL(alpha): CL0 0.05, CLalpha 4.2 /rad (AR 5 lifting-line), CLmax 1.0 at 16 deg</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <table>
            <independentVar>aero/alpha-rad</independentVar>
            <tableData>
                -0.500   -0.6000
                -0.200   -0.7900
                 0.000    0.0500
                 0.200    0.8900
                 0.240    0.9700
                 0.280    1.0000
                 0.320    0.9400
                 0.400    0.8200
                 0.600    0.7000
                 1.000    0.4000
            </tableData>
          </table>
        </product>
      </function>
      <function name="aero/force/lift_q">
        <description>CLq 3.0 per rad of q c/(2V)</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>aero/ci2vel</property>
          <property>velocities/q-aero-rad_sec</property>
          <value>3.0</value>
        </product>
      </function>
      <function name="aero/force/lift_de">
        <description>CLde 0.25 /rad of elevon (symmetric) deflection</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>fcs/elevator-pos-rad</property>
          <value>0.25</value>
        </product>
      </function>
    </axis>
    <axis name="DRAG">
      <function name="aero/force/drag_alpha">
        <description>CD = 0.028 + 0.08 CL^2 (e 0.8, AR 5), plus post-stall rise</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <table>
            <independentVar>aero/alpha-rad</independentVar>
            <tableData>
                -0.500    0.3208
                -0.200    0.0779
                 0.000    0.0282
                 0.200    0.0914
                 0.240    0.1033
                 0.280    0.1080
                 0.320    0.1467
                 0.400    0.2258
                 0.600    0.4512
                 1.000    0.9048
            </tableData>
          </table>
        </product>
      </function>
      <function name="aero/force/drag_beta">
        <description>CD from sideslip, 0.3 beta^2</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>aero/beta-rad</property>
          <property>aero/beta-rad</property>
          <value>0.3</value>
        </product>
      </function>
    </axis>
    <axis name="SIDE">
      <function name="aero/force/side_beta">
        <description>CYbeta -0.35 /rad (fuselage + wingtip fins)</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>aero/beta-rad</property>
          <value>-0.35</value>
        </product>
      </function>
      <function name="aero/force/side_dr">
        <description>CYdr -0.08 /rad (positive rudder yaws nose right)</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>fcs/rudder-pos-rad</property>
          <value>-0.08</value>
        </product>
      </function>
    </axis>
    <axis name="ROLL">
      <function name="aero/moment/roll_beta">
        <description>Clbeta -0.10 /rad (sweep dihedral effect)</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/bw-ft</property>
          <property>aero/beta-rad</property>
          <value>-0.10</value>
        </product>
      </function>
      <function name="aero/moment/roll_p">
        <description>Clp -0.45 roll damping</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/bw-ft</property>
          <property>aero/bi2vel</property>
          <property>velocities/p-aero-rad_sec</property>
          <value>-0.45</value>
        </product>
      </function>
      <function name="aero/moment/roll_r">
        <description>Clr 0.12</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/bw-ft</property>
          <property>aero/bi2vel</property>
          <property>velocities/r-aero-rad_sec</property>
          <value>0.12</value>
        </product>
      </function>
      <function name="aero/moment/roll_da">
        <description>Clda 0.18 /rad of differential elevon</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/bw-ft</property>
          <property>fcs/left-aileron-pos-rad</property>
          <value>0.18</value>
        </product>
      </function>
      <function name="aero/moment/roll_dr">
        <description>Cldr 0.005 /rad</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/bw-ft</property>
          <property>fcs/rudder-pos-rad</property>
          <value>0.005</value>
        </product>
      </function>
    </axis>
    <axis name="PITCH">
      <function name="aero/moment/pitch_0">
        <description>Cm0 0.015 (reflexed section)</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/cbarw-ft</property>
          <value>0.015</value>
        </product>
      </function>
      <function name="aero/moment/pitch_alpha">
        <description>Cmalpha -0.45 /rad: static margin about 11 percent MAC</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/cbarw-ft</property>
          <property>aero/alpha-rad</property>
          <value>-0.45</value>
        </product>
      </function>
      <function name="aero/moment/pitch_q">
        <description>Cmq -5.0 pitch damping</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/cbarw-ft</property>
          <property>aero/ci2vel</property>
          <property>velocities/q-aero-rad_sec</property>
          <value>-5.0</value>
        </product>
      </function>
      <function name="aero/moment/pitch_alphadot">
        <description>Cmalphadot -1.0</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/cbarw-ft</property>
          <property>aero/ci2vel</property>
          <property>aero/alphadot-rad_sec</property>
          <value>-1.0</value>
        </product>
      </function>
      <function name="aero/moment/pitch_de">
        <description>Cmde -0.35 /rad (positive elevon trailing edge down, nose down)</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/cbarw-ft</property>
          <property>fcs/elevator-pos-rad</property>
          <value>-0.35</value>
        </product>
      </function>
    </axis>
    <axis name="YAW">
      <function name="aero/moment/yaw_beta">
        <description>Cnbeta 0.06 /rad (wingtip fins, weathercock stable)</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/bw-ft</property>
          <property>aero/beta-rad</property>
          <value>0.06</value>
        </product>
      </function>
      <function name="aero/moment/yaw_p">
        <description>Cnp -0.03</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/bw-ft</property>
          <property>aero/bi2vel</property>
          <property>velocities/p-aero-rad_sec</property>
          <value>-0.03</value>
        </product>
      </function>
      <function name="aero/moment/yaw_r">
        <description>Cnr -0.10 yaw damping</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/bw-ft</property>
          <property>aero/bi2vel</property>
          <property>velocities/r-aero-rad_sec</property>
          <value>-0.1</value>
        </product>
      </function>
      <function name="aero/moment/yaw_da">
        <description>Cnda -0.008 /rad adverse yaw of elevons</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/bw-ft</property>
          <property>fcs/left-aileron-pos-rad</property>
          <value>-0.008</value>
        </product>
      </function>
      <function name="aero/moment/yaw_dr">
        <description>Cndr 0.04 /rad (positive rudder yaws nose right)</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/bw-ft</property>
          <property>fcs/rudder-pos-rad</property>
          <value>0.04</value>
        </product>
      </function>
    </axis>
  </aerodynamics>
</fdm_config>
