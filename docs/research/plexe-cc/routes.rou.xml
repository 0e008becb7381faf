<routes>
  <vType id="cc" carFollowModel="CC" accel="2.5" decel="9.0" length="4" minGap="1.5" maxSpeed="50" speedFactor="1" sigma="0"
         tauEngine="0.5" lanesCount="1" ccAccel="1.5" ccDecel="1.5"/>
  <route id="r" edges="e"/>
</routes>
