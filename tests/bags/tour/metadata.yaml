rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 8720000000
  starting_time:
    nanoseconds_since_epoch: 1767225600001000000
  message_count: 664
  topics_with_message_count:
    - topic_metadata:
        name: /head_rgbd_sensor/depth_registered/image_rect_raw
        type: sensor_msgs/msg/Image
        serialization_format: cdr
        offered_qos_profiles: [{history: keep_last, depth: 5, reliability: best_effort, durability: volatile, deadline: {sec: 9223372036, nsec: 854775807}, lifespan: {sec: 9223372036, nsec: 854775807}, liveliness: automatic, liveliness_lease_duration: {sec: 9223372036, nsec: 854775807}, avoid_ros_namespace_conventions: false}]
        type_description_hash: ""
      message_count: 131
    - topic_metadata:
        name: /joint_states
        type: sensor_msgs/msg/JointState
        serialization_format: cdr
        offered_qos_profiles: [{history: keep_last, depth: 10, reliability: reliable, durability: volatile, deadline: {sec: 9223372036, nsec: 854775807}, lifespan: {sec: 9223372036, nsec: 854775807}, liveliness: automatic, liveliness_lease_duration: {sec: 9223372036, nsec: 854775807}, avoid_ros_namespace_conventions: false}]
        type_description_hash: ""
      message_count: 437
    - topic_metadata:
        name: /camera_height
        type: std_msgs/msg/Float64
        serialization_format: cdr
        offered_qos_profiles: [{history: keep_last, depth: 10, reliability: reliable, durability: volatile, deadline: {sec: 9223372036, nsec: 854775807}, lifespan: {sec: 9223372036, nsec: 854775807}, liveliness: automatic, liveliness_lease_duration: {sec: 9223372036, nsec: 854775807}, avoid_ros_namespace_conventions: false}]
        type_description_hash: ""
      message_count: 88
    - topic_metadata:
        name: /context
        type: std_msgs/msg/String
        serialization_format: cdr
        offered_qos_profiles: [{history: keep_last, depth: 100, reliability: reliable, durability: volatile, deadline: {sec: 9223372036, nsec: 854775807}, lifespan: {sec: 9223372036, nsec: 854775807}, liveliness: automatic, liveliness_lease_duration: {sec: 9223372036, nsec: 854775807}, avoid_ros_namespace_conventions: false}]
        type_description_hash: ""
      message_count: 4
    - topic_metadata:
        name: /instruction
        type: std_msgs/msg/String
        serialization_format: cdr
        offered_qos_profiles: [{history: keep_last, depth: 100, reliability: reliable, durability: volatile, deadline: {sec: 9223372036, nsec: 854775807}, lifespan: {sec: 9223372036, nsec: 854775807}, liveliness: automatic, liveliness_lease_duration: {sec: 9223372036, nsec: 854775807}, avoid_ros_namespace_conventions: false}]
        type_description_hash: ""
      message_count: 4
  compression_format: ""
  compression_mode: ""
  relative_file_paths:
    - tour_0.mcap
  files:
    - path: tour_0.mcap
      starting_time:
        nanoseconds_since_epoch: 1767225600001000000
      duration:
        nanoseconds: 8720000000
      message_count: 664
  custom_data:
    "mmcgan.expected": "[{\"index\":0,\"log_time_ns\":1767225601800000000,\"instruction\":\"Would you please pack away the bottle of water?\",\"context\":\"You are holding the mineral water.\",\"classes\":{\"desk-2/right\":\"A1\",\"drawer-3/drawer-1\":\"A3\",\"table-2/far-left\":\"A3\"}},{\"index\":1,\"log_time_ns\":1767225606842158084,\"instruction\":\"Lay the snack bag back on the white table.\",\"context\":\"The chips is already in the drawer.\",\"classes\":{\"desk-2/right\":\"A3\",\"drawer-3/drawer-1\":\"A4\",\"table-2/far-left\":\"A4\"}},{\"index\":2,\"log_time_ns\":1767225607542158084,\"instruction\":\"Could you take the kitchen sponge and put it away?\",\"context\":\"Somebody put the sponge in the open drawer.\",\"classes\":{\"desk-2/right\":\"A1\",\"drawer-3/drawer-1\":\"A4\",\"table-2/far-left\":\"A3\"}},{\"index\":3,\"log_time_ns\":1767225608242158084,\"instruction\":\"Kindly place the tissue box on the white table.\",\"context\":\"The robot has the tissues in its hand.\",\"classes\":{\"desk-2/right\":\"A3\",\"drawer-3/drawer-1\":\"A4\",\"table-2/far-left\":\"A4\"}}]"
    "mmcgan.scenario": "{\"seed\":11,\"scenario\":\"tour\",\"areas\":3,\"instructions\":3,\"depth_hz\":15.0,\"dwell_s\":1.0}"
  ros_distro: jazzy
