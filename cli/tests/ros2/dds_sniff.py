#!/usr/bin/env python3
"""Count DDS packets that leave or reach this host on any interface but loopback.

Opens one AF_PACKET socket on every interface (root or CAP_NET_RAW), prints "ready",
then counts IPv4 UDP packets to a DDS port (7400 and up, RTPS's port mapping for domains
0 to 232) or to DDS's discovery multicast group 239.255.0.1, on every interface except
`lo`, until its standard input closes; then prints one JSON line with the counts per
interface, a few of the packets seen, and the count on loopback (which shows that the
sniffer does see the DDS traffic). Used by cli/tests/it/ros2_rclpy.rs to check that
`ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST` keeps every participant on loopback.
"""

import json
import socket
import struct
import sys
import threading

ETH_P_ALL = 0x0003
DDS_PORTS = range(7400, 7400 + 250 * 233 + 250)
DISCOVERY_GROUP = socket.inet_aton("239.255.0.1")

sock = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.ntohs(ETH_P_ALL))
sock.settimeout(0.2)
counts, samples, seen = {}, [], [0]
done = threading.Event()


def wait_for_eof():
    sys.stdin.read()
    done.set()


threading.Thread(target=wait_for_eof, daemon=True).start()
print("ready", flush=True)
while not done.is_set():
    try:
        frame, addr = sock.recvfrom(65535)
    except socket.timeout:
        continue
    iface = addr[0]
    if len(frame) < 14 + 20 + 8:
        continue
    if struct.unpack("!H", frame[12:14])[0] != 0x0800:
        continue
    ip = frame[14:]
    ihl = (ip[0] & 0x0F) * 4
    if ip[9] != 17:  # UDP
        continue
    dst = ip[16:20]
    sport, dport = struct.unpack("!HH", ip[ihl:ihl + 4])
    if dport in DDS_PORTS or sport in DDS_PORTS or dst == DISCOVERY_GROUP:
        if iface == "lo":
            seen[0] += 1  # the positive control: DDS on loopback is seen
            continue
        counts[iface] = counts.get(iface, 0) + 1
        if len(samples) < 5:
            samples.append({"iface": iface, "src": socket.inet_ntoa(ip[12:16]),
                            "dst": socket.inet_ntoa(dst), "sport": sport, "dport": dport})
print(json.dumps({"dds_packets_off_loopback": sum(counts.values()), "by_interface": counts,
                  "samples": samples, "dds_packets_on_loopback": seen[0]}), flush=True)
