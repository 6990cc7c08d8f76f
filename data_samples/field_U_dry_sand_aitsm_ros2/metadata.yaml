rosbag2_bagfile_information:
  compression_format: zstd
  compression_mode: file
  custom_data: null
  duration:
    nanoseconds: 34460000000
  files:
  - duration:
      nanoseconds: 34460000000
    message_count: 11031
    path: field_U_dry_sand_aitsm_ros2.db3.zstd
    starting_time:
      nanoseconds_since_epoch: 1777636800000000000
  message_count: 11031
  relative_file_paths:
  - field_U_dry_sand_aitsm_ros2.db3.zstd
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1777636800000000000
  storage_identifier: sqlite3
  topics_with_message_count:
  - message_count: 3447
    topic_metadata:
      name: /joint_states
      offered_qos_profiles: ''
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: 
        RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  - message_count: 3447
    topic_metadata:
      name: /wheel_cmd
      offered_qos_profiles: ''
      serialization_format: cdr
      type: std_msgs/msg/Float64MultiArray
      type_description_hash: 
        RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f
  - message_count: 3447
    topic_metadata:
      name: /motor_voltage
      offered_qos_profiles: ''
      serialization_format: cdr
      type: std_msgs/msg/Float64MultiArray
      type_description_hash: 
        RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f
  - message_count: 345
    topic_metadata:
      name: /odom
      offered_qos_profiles: ''
      serialization_format: cdr
      type: nav_msgs/msg/Odometry
      type_description_hash: 
        RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0
  - message_count: 345
    topic_metadata:
      name: /sinkage
      offered_qos_profiles: ''
      serialization_format: cdr
      type: std_msgs/msg/Float64
      type_description_hash: 
        RIHS01_705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a
  version: 8
