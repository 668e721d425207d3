<?xml version="1.0"?>
<!--
  electric_5kW.xml: brushless electric motor of the angprof delta_pusher UAV.
  5 kW shaft power at full throttle (throttle scales shaft power linearly). Cruise at
  35 m/s needs about 2.3 kW, so the motor has margin to climb at full weight.
-->
<electric_engine name="electric_5kW">
  <power unit="WATTS"> 5000.0 </power>
</electric_engine>
