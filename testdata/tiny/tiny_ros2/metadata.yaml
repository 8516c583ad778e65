rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 295000000
  files:
  - duration:
      nanoseconds: 295000000
    message_count: 64
    path: tiny_ros2.mcap
    starting_time:
      nanoseconds_since_epoch: 1700000000004228724
  message_count: 64
  relative_file_paths:
  - tiny_ros2.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1700000000004228724
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 2
    topic_metadata:
      name: /velodyne_points
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/PointCloud2
      type_description_hash: 
        RIHS01_9198cabf7da3796ae6fe19c4cb3bdd3525492988c70522628af5daa124bae2b5
  - message_count: 2
    topic_metadata:
      name: /livox/lidar
      offered_qos_profiles: []
      serialization_format: cdr
      type: livox_ros_driver/msg/CustomMsg
      type_description_hash: 
        RIHS01_94041b4794f52c1d81def2989107fc898a62dacb7a39d5dbe80d4b55e538bf6d
  - message_count: 60
    topic_metadata:
      name: /livox/imu
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/Imu
      type_description_hash: 
        RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b
  version: 9
