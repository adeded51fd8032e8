<?xml version="1.0" encoding="UTF-8" ?>
<!--
  mhmr Fast DDS profile (Fast DDS 2.14) for a team that spans hosts on one subnet
  (the "subnet" discovery of `mhmr run` and mhmr_common.ros_env.ros_environment()).
  The host-only default is fastdds_localhost.xml; this file is only used when asked for.

  - UDPv4 is the only transport. Shared memory is off on purpose: processes on other
    hosts cannot share memory anyway, and processes on one host would use it instead
    of the network. Network namespaces of one host share /dev/shm, so whether a team
    split over them keeps talking after its link is cut would rest on how Fast DDS
    tells hosts apart (measured with 2.14.5: namespaces did not pair over SHM; each
    mapped only its own segments), and test/test_multihost.py would prove less. With
    UDP only, the network is the one path. The builtin transports are off for the
    same reason (they include SHM).
  - No interfaceWhiteList: which interface faces the team's subnet differs from host
    to host, and a list naming one would have to be edited per machine. The loopback-
    only restriction of the host profile (127.0.0.1 everywhere) must not be here:
    nothing would leave the host.
  - Discovery is the standard DDS one, SPDP multicast to 239.255.0.1 on port
    7400 + 250 * ROS_DOMAIN_ID (Fast DDS's default, so not repeated here: the port
    depends on the domain), not initial peers. Multicast finds every participant on
    the subnet without anyone knowing the hosts' addresses in advance, so the same
    file serves every host and a robot joins by being on the subnet with the same
    domain id; it also needs no probing of participant ids. Each participant still
    binds a unicast discovery port of its own (7410 + 250 * ROS_DOMAIN_ID + 2 * id),
    trying the next id while the port is taken: mutation_tries 120, as in the host
    profile, lets up to 120 processes of a domain share one host (Fast DDS's default
    of 100 leaves the 101st without a port, so nobody discovers it). Initial peers
    would mean a per-deployment list of addresses: that is what
    ros_environment(hosts="a,b") / ROS_STATIC_PEERS already offer, for networks
    that drop multicast (many Wi-Fi and cloud networks do).
  - TTL 1: multicast datagrams are not forwarded past the first router, so discovery
    stays on the subnet.
  - ROS_AUTOMATIC_DISCOVERY_RANGE stays unset (rmw's default leaves this profile in
    charge) and ROS_STATIC_PEERS too.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>mhmr_udp_subnet</transport_id>
        <type>UDPv4</type>
        <TTL>1</TTL>
      </transport_descriptor>
    </transport_descriptors>

    <participant profile_name="mhmr_subnet_participant" is_default_profile="true">
      <rtps>
        <builtin>
          <mutation_tries>120</mutation_tries>
        </builtin>
        <useBuiltinTransports>false</useBuiltinTransports>
        <userTransports>
          <transport_id>mhmr_udp_subnet</transport_id>
        </userTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
