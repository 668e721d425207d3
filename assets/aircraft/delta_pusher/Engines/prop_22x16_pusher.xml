<?xml version="1.0"?>
<!--
  prop_22x16_pusher.xml: two-blade fixed-pitch pusher propeller, 22 in (0.559 m) diameter,
  16 in pitch (P/D about 0.73), for the angprof delta_pusher UAV.

  C_THRUST and C_POWER versus advance ratio J = V / (n D) are generic smooth curves of a
  P/D 0.7-0.8 two-blade propeller (shape after published wind-tunnel data of small fixed-pitch
  propellers; peak efficiency about 0.8 near J = 0.7). They are assumptions, not measurements.
-->
<propeller name="prop_22x16_pusher">
  <ixx unit="KG*M2"> 0.004 </ixx>
  <diameter unit="IN"> 22 </diameter>
  <numblades> 2 </numblades>
  <constspeed> 0 </constspeed>
  <table name="C_THRUST" type="internal">
    <tableData>
      0.0   0.100
      0.2   0.095
      0.4   0.085
      0.6   0.066
      0.8   0.040
      1.0   0.010
      1.1  -0.005
      1.2  -0.020
    </tableData>
  </table>
  <table name="C_POWER" type="internal">
    <tableData>
      0.0   0.055
      0.2   0.055
      0.4   0.053
      0.6   0.050
      0.8   0.040
      1.0   0.018
      1.1   0.007
      1.2  -0.004
    </tableData>
  </table>
</propeller>
