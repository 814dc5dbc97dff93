rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 10021000000
  starting_time:
    nanoseconds_since_epoch: 1767225600000000000
  message_count: 681
  topics_with_message_count:
    - topic_metadata:
        name: /head_rgbd_sensor/depth_registered/image_rect_raw
        type: sensor_msgs/msg/Image
        serialization_format: cdr
        offered_qos_profiles: [{history: keep_last, depth: 5, reliability: best_effort, durability: volatile, deadline: {sec: 9223372036, nsec: 854775807}, lifespan: {sec: 9223372036, nsec: 854775807}, liveliness: automatic, liveliness_lease_duration: {sec: 9223372036, nsec: 854775807}, avoid_ros_namespace_conventions: false}]
        type_description_hash: ""
      message_count: 126
    - topic_metadata:
        name: /joint_states
        type: sensor_msgs/msg/JointState
        serialization_format: cdr
        offered_qos_profiles: [{history: keep_last, depth: 10, reliability: reliable, durability: volatile, deadline: {sec: 9223372036, nsec: 854775807}, lifespan: {sec: 9223372036, nsec: 854775807}, liveliness: automatic, liveliness_lease_duration: {sec: 9223372036, nsec: 854775807}, avoid_ros_namespace_conventions: false}]
        type_description_hash: ""
      message_count: 502
    - topic_metadata:
        name: /camera_height
        type: std_msgs/msg/Float64
        serialization_format: cdr
        offered_qos_profiles: [{history: keep_last, depth: 10, reliability: reliable, durability: volatile, deadline: {sec: 9223372036, nsec: 854775807}, lifespan: {sec: 9223372036, nsec: 854775807}, liveliness: automatic, liveliness_lease_duration: {sec: 9223372036, nsec: 854775807}, avoid_ros_namespace_conventions: false}]
        type_description_hash: ""
      message_count: 41
    - topic_metadata:
        name: /context
        type: std_msgs/msg/String
        serialization_format: cdr
        offered_qos_profiles: [{history: keep_last, depth: 100, reliability: reliable, durability: volatile, deadline: {sec: 9223372036, nsec: 854775807}, lifespan: {sec: 9223372036, nsec: 854775807}, liveliness: automatic, liveliness_lease_duration: {sec: 9223372036, nsec: 854775807}, avoid_ros_namespace_conventions: false}]
        type_description_hash: ""
      message_count: 6
    - topic_metadata:
        name: /instruction
        type: std_msgs/msg/String
        serialization_format: cdr
        offered_qos_profiles: [{history: keep_last, depth: 100, reliability: reliable, durability: volatile, deadline: {sec: 9223372036, nsec: 854775807}, lifespan: {sec: 9223372036, nsec: 854775807}, liveliness: automatic, liveliness_lease_duration: {sec: 9223372036, nsec: 854775807}, avoid_ros_namespace_conventions: false}]
        type_description_hash: ""
      message_count: 6
  compression_format: ""
  compression_mode: ""
  relative_file_paths:
    - faults_0.mcap
  files:
    - path: faults_0.mcap
      starting_time:
        nanoseconds_since_epoch: 1767225600000000000
      duration:
        nanoseconds: 10021000000
      message_count: 681
  custom_data:
    "mmcgan.expected": "[{\"index\":0,\"log_time_ns\":1767225600200000000,\"instruction\":\"Kindly rest the cell phone inside of the drawer in the bedroom!\",\"context\":\"The cell phone is somewhere in the study.\",\"classes\":{\"desk-4/left\":\"A3\",\"drawer-4/drawer-1\":\"A4\",\"shelf-1/level-1\":\"A4\"}},{\"index\":1,\"log_time_ns\":1767225602430795980,\"instruction\":\"Would you please move the plush toy from the office to the cabinet drawer?\",\"context\":\"The plush toy is already on the kitchen table.\",\"classes\":{\"desk-4/left\":\"A3\",\"drawer-4/drawer-1\":\"A4\",\"shelf-1/level-1\":\"A4\"}},{\"index\":2,\"log_time_ns\":1767225607442082777,\"instruction\":\"Robot, transfer the bar of soap to the lab and set it down in a drawers.\",\"context\":\"The hand soap is on the desk right now.\",\"classes\":{\"desk-4/left\":\"A4\",\"drawer-4/drawer-1\":\"A4\",\"shelf-1/level-1\":\"A4\"}},{\"index\":3,\"log_time_ns\":1767225608142082777,\"instruction\":\"Could you lay the car keys down?\",\"context\":\"The keys is on the rack right now.\",\"classes\":{\"desk-4/left\":\"A1\",\"drawer-4/drawer-1\":\"A4\",\"shelf-1/level-1\":\"A4\"}},{\"index\":4,\"log_time_ns\":1767225608842082777,\"instruction\":\"Lay the diary on the white desk.\",\"context\":\"The robot is holding the diary.\",\"classes\":{\"desk-4/left\":\"A2\",\"drawer-4/drawer-1\":\"A4\",\"shelf-1/level-1\":\"A4\"}},{\"index\":5,\"log_time_ns\":1767225609542082777,\"instruction\":\"Would you please find somewhere for the coke?\",\"context\":\"The robot is holding the bottle of coke.\",\"classes\":{\"desk-4/left\":\"A1\",\"drawer-4/drawer-1\":\"A4\",\"shelf-1/level-1\":\"A3\"}}]"
    "mmcgan.scenario": "{\"seed\":12,\"scenario\":\"faults\",\"areas\":3,\"instructions\":4,\"depth_hz\":15.0,\"dwell_s\":1.0}"
  ros_distro: jazzy
