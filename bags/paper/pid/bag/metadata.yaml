rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 3600000000000
  starting_time:
    nanoseconds_since_epoch: 0
  message_count: 482
  topics_with_message_count:
  - topic_metadata:
      name: /pid/patient/blood_volume
      type: std_msgs/msg/Float64
      serialization_format: cdr
      offered_qos_profiles:
      - history: keep_last
        depth: 100
        reliability: reliable
        durability: volatile
        deadline: &id001
          sec: 9223372036
          nsec: 854775807
        lifespan: *id001
        liveliness: automatic
        liveliness_lease_duration: *id001
        avoid_ros_namespace_conventions: false
      type_description_hash: ''
    message_count: 60
  - topic_metadata:
      name: /pid/patient/blood_volume_true
      type: std_msgs/msg/Float64
      serialization_format: cdr
      offered_qos_profiles:
      - history: keep_last
        depth: 100
        reliability: reliable
        durability: volatile
        deadline: &id002
          sec: 9223372036
          nsec: 854775807
        lifespan: *id002
        liveliness: automatic
        liveliness_lease_duration: *id002
        avoid_ros_namespace_conventions: false
      type_description_hash: ''
    message_count: 61
  - topic_metadata:
      name: /pid/patient/hemorrhage_rate
      type: std_msgs/msg/Float64
      serialization_format: cdr
      offered_qos_profiles:
      - history: keep_last
        depth: 100
        reliability: reliable
        durability: volatile
        deadline: &id003
          sec: 9223372036
          nsec: 854775807
        lifespan: *id003
        liveliness: automatic
        liveliness_lease_duration: *id003
        avoid_ros_namespace_conventions: false
      type_description_hash: ''
    message_count: 60
  - topic_metadata:
      name: /pid/infusion_rate/command
      type: std_msgs/msg/Float64
      serialization_format: cdr
      offered_qos_profiles:
      - history: keep_last
        depth: 100
        reliability: reliable
        durability: volatile
        deadline: &id004
          sec: 9223372036
          nsec: 854775807
        lifespan: *id004
        liveliness: automatic
        liveliness_lease_duration: *id004
        avoid_ros_namespace_conventions: false
      type_description_hash: ''
    message_count: 60
  - topic_metadata:
      name: /pid/pump/infusion_rate
      type: std_msgs/msg/Float64
      serialization_format: cdr
      offered_qos_profiles:
      - history: keep_last
        depth: 100
        reliability: reliable
        durability: volatile
        deadline: &id005
          sec: 9223372036
          nsec: 854775807
        lifespan: *id005
        liveliness: automatic
        liveliness_lease_duration: *id005
        avoid_ros_namespace_conventions: false
      type_description_hash: ''
    message_count: 60
  - topic_metadata:
      name: /pid/pump/infused_volume
      type: std_msgs/msg/Float64
      serialization_format: cdr
      offered_qos_profiles:
      - history: keep_last
        depth: 100
        reliability: reliable
        durability: volatile
        deadline: &id006
          sec: 9223372036
          nsec: 854775807
        lifespan: *id006
        liveliness: automatic
        liveliness_lease_duration: *id006
        avoid_ros_namespace_conventions: false
      type_description_hash: ''
    message_count: 60
  - topic_metadata:
      name: /pid/controller/plan
      type: std_msgs/msg/Float64MultiArray
      serialization_format: cdr
      offered_qos_profiles:
      - history: keep_last
        depth: 100
        reliability: reliable
        durability: volatile
        deadline: &id007
          sec: 9223372036
          nsec: 854775807
        lifespan: *id007
        liveliness: automatic
        liveliness_lease_duration: *id007
        avoid_ros_namespace_conventions: false
      type_description_hash: ''
    message_count: 0
  - topic_metadata:
      name: /pid/controller/estimate
      type: std_msgs/msg/Float64MultiArray
      serialization_format: cdr
      offered_qos_profiles:
      - history: keep_last
        depth: 100
        reliability: reliable
        durability: volatile
        deadline: &id008
          sec: 9223372036
          nsec: 854775807
        lifespan: *id008
        liveliness: automatic
        liveliness_lease_duration: *id008
        avoid_ros_namespace_conventions: false
      type_description_hash: ''
    message_count: 0
  - topic_metadata:
      name: /diagnostics
      type: diagnostic_msgs/msg/DiagnosticArray
      serialization_format: cdr
      offered_qos_profiles:
      - history: keep_last
        depth: 100
        reliability: reliable
        durability: transient_local
        deadline: &id009
          sec: 9223372036
          nsec: 854775807
        lifespan: *id009
        liveliness: automatic
        liveliness_lease_duration: *id009
        avoid_ros_namespace_conventions: false
      type_description_hash: ''
    message_count: 121
  compression_format: ''
  compression_mode: ''
  relative_file_paths:
  - bag_0.mcap
  files:
  - path: bag_0.mcap
    starting_time:
      nanoseconds_since_epoch: 0
    duration:
      nanoseconds: 3600000000000
    message_count: 482
  custom_data: {}
  ros_distro: kilted
