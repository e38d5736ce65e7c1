# torque_limit: actuators limited to 20 N m per wheel, in the plant (what the motors can
# deliver) and in the controller (so it knows, and its anti-windup acts: conditional
# integration, twmr_control/controller.py). The start-up demand is about 92 N m, so the
# first second is spent in saturation; afterwards the paper's tracking is recovered.
plant_node:
  ros__parameters:
    torque_limit_nm: 20.0
controller_node:
  ros__parameters:
    torque_limit_nm: 20.0
