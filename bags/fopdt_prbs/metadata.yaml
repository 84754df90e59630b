rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 7998522090
  files:
  - duration:
      nanoseconds: 7998522090
    message_count: 8000
    path: fopdt_prbs.mcap
    starting_time:
      nanoseconds_since_epoch: 1797151701860896471
  message_count: 8000
  relative_file_paths:
  - fopdt_prbs.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1797151701860896471
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 4000
    topic_metadata:
      name: /plant/input
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: 
        RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  - message_count: 4000
    topic_metadata:
      name: /plant/measurement
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: 
        RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  version: 9
