# odom_latency_dropout: odometry arrives 20 ms late (2 control periods; latency is rounded
# to whole periods, twmr_sim/odometry.py) and 10 % of the samples are lost at random. On a
# lost sample the controller does not step and the plant holds the last torque; after
# command_timeout_s without a command it brakes. Shows the cost of loop delay and missing
# samples on the paper's controller.
plant_node:
  ros__parameters:
    odom_latency_s: 0.02
    odom_dropout: 0.1
    seed: 2
    command_timeout_s: 0.5
    timeout_action: brake
    brake_torque_nm: 20.0
