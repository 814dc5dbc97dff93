rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 9342082777
  starting_time:
    nanoseconds_since_epoch: 1767225600200000000
  message_count: 6
  topics_with_message_count:
    - topic_metadata:
        name: /target_area_likelihood
        type: mmcgan_msgs/msg/TargetAreaLikelihoodArray
        serialization_format: cdr
        offered_qos_profiles: [{history: keep_last, depth: 100, reliability: reliable, durability: volatile, deadline: {sec: 9223372036, nsec: 854775807}, lifespan: {sec: 9223372036, nsec: 854775807}, liveliness: automatic, liveliness_lease_duration: {sec: 9223372036, nsec: 854775807}, avoid_ros_namespace_conventions: false}]
        type_description_hash: ""
      message_count: 6
  compression_format: ""
  compression_mode: ""
  relative_file_paths:
    - answers_0.mcap
  files:
    - path: answers_0.mcap
      starting_time:
        nanoseconds_since_epoch: 1767225600200000000
      duration:
        nanoseconds: 9342082777
      message_count: 6
  custom_data: ~
  ros_distro: jazzy
