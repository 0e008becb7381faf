<edges>
  <edge id="e" from="a" to="b" numLanes="1" speed="40"/>
</edges>
