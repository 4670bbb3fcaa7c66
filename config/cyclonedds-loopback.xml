<?xml version="1.0" encoding="UTF-8"?>
<!-- Cyclone DDS for tests, CI and the quick start: loopback only, no multicast, unicast
     discovery to 127.0.0.1. ParticipantIndex auto gives each participant a fixed port that
     unicast discovery can find (the default picks random ports). -->
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain Id="any">
    <General>
      <Interfaces>
        <NetworkInterface name="lo" multicast="false" />
      </Interfaces>
      <AllowMulticast>false</AllowMulticast>
      <EnableMulticastLoopback>false</EnableMulticastLoopback>
    </General>
    <Discovery>
      <ParticipantIndex>auto</ParticipantIndex>
      <MaxAutoParticipantIndex>32</MaxAutoParticipantIndex>
      <Peers>
        <Peer address="127.0.0.1" />
      </Peers>
    </Discovery>
  </Domain>
</CycloneDDS>
