# The controller's and the vision node's configuration for the hardware test
# (test/hardware.test): the sensors and the estimator; the dies come as an
# action goal from the driver, which has its own plant and camera.
name: user's machine
dies: {offsets_um: [0, 0, 0, 0, 0]}   # only their count and pitch would be used; the job is the goal's
simulation: {machine: full}
