# nominal: the paper as published (config/paper.yaml unchanged): ISMC with sign() switching,
# perfect model, no disturbance, no actuator limit, perfect odometry. The reference for every
# other scenario. Layered over config/paper.yaml by `twmr run --scenario nominal`.
controller_node:
  ros__parameters:
    law: ismc
    switching: sign
