# Source me: keep DDS on this machine and off other runs' domains.
# Respects values the user already set.
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( (RANDOM % 92) + 10 ))}"   # 10-101 (Fast DDS, one host)
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
# UDPv4 on 127.0.0.1 only, no shared memory (why: fluid_ros/graph/loopback.fastdds.xml)
export FASTDDS_DEFAULT_PROFILES_FILE="${FASTDDS_DEFAULT_PROFILES_FILE:-$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)/fluid_ros/graph/loopback.fastdds.xml}"
