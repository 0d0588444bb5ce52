rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    generator: simulate --scenario paper_2ms --seed 0 --sensor ideal --out 
      bags/paper_2ms_ideal --overwrite --quiet
    scenario: paper_2ms
  duration:
    nanoseconds: 20000000000
  files:
  - duration:
      nanoseconds: 20000000000
    message_count: 43005
    path: paper_2ms_ideal.mcap
    starting_time:
      nanoseconds_since_epoch: 1000000000
  message_count: 43005
  relative_file_paths:
  - paper_2ms_ideal.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1000000000
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 20001
    topic_metadata:
      name: /vehicle/imu
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/Imu
      type_description_hash: 
        RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b
  - message_count: 1001
    topic_metadata:
      name: /vehicle/odom
      offered_qos_profiles: []
      serialization_format: cdr
      type: nav_msgs/msg/Odometry
      type_description_hash: 
        RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0
  - message_count: 20001
    topic_metadata:
      name: /bridge_sim/imu
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/Imu
      type_description_hash: 
        RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b
  - message_count: 2001
    topic_metadata:
      name: /bridge_sim/odom
      offered_qos_profiles: []
      serialization_format: cdr
      type: nav_msgs/msg/Odometry
      type_description_hash: 
        RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0
  - message_count: 1
    topic_metadata:
      name: /bridge_sim/scenario
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/String
      type_description_hash: 
        RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18
  version: 9
