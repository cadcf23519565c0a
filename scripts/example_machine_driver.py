#!/usr/bin/python3
"""A machine driver written from the README's topic contract alone: an
example of what a user connects to the controller, and the hardware test's
machine (test/hardware.test).  It knows nothing of the project's simulator.

Its own plant is a 1-DOF mass-damper (m x'' = -c x' + f), stepped exactly
(zero-order hold) at h = 125 us in its own lock-step: it publishes the
encoder as sensor_msgs/JointState, waits for the controller's
poi_motion/ForceCommand answering that sample's stamp, applies the force for
one period, and so on.  Every h_vision it renders a plain picture of the dies
near its camera with OpenCV (a 1024 px sensor, a 256 px ROI placed where the
command's camera_roi_m asks, blur and noise) and publishes it with its
sensor_msgs/CameraInfo (roi = the window).  The job goes to the controller
as an actionlib goal (controller/place_dies).  Its own truth (the die offsets
the controller does not know) scores the result.

    ./example_machine_driver.py [_dies:=5] [_offsets_um:="[20, 15, 10, 5, 0]"]

What it takes from the contract: topics joint_states, camera/image +
camera/camera_info, command, controller/task, controller/place_dies; units SI;
stamps = sample times (the camera's: mid-exposure).  Calibrations that must
agree with the controller's configuration: the pixel size (the vision node's
camera.pixel_um), the camera pose (the controller's ~camera_x_m, here 0),
the sample period (the controller's sensors.h_encoder_ms).
"""
import math
import os
import sys
import threading

import numpy as np
import rospy
from scipy.linalg import expm

H = 125e-6             # sample period [s]
MASS, DAMPING = 4.0, 40.0  # the plant [kg], [N s/m]
PITCH = 220e-6         # die pitch [m]
DIE = 200e-6           # die size [m]
PIXEL = 3.5e-6         # object-side pixel [m] (calibration: the vision node's camera.pixel_um)
SENSOR_PX, ROI_PX = 1024, 256
FRAME_EVERY = 8        # h_vision = 1 ms
ENCODER_NOISE = 5e-9   # [m]
READ_NOISE = 4.0       # [grey]


class Machine:
    def __init__(self, offsets_m, seed=7):
        import actionlib
        import cv2
        sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
        from poi_motion_msgs import message_module
        message_module()  # puts poi_motion.msg on the path
        from poi_motion.msg import ControllerTask, ForceCommand, PlaceDiesAction
        from sensor_msgs.msg import CameraInfo, Image, JointState
        self.cv2, self.Image, self.CameraInfo, self.JointState = cv2, Image, CameraInfo, JointState
        self.offsets = list(offsets_m)
        self.nominal = [-i * PITCH for i in range(len(self.offsets))]
        self.rng = np.random.default_rng(seed)
        # Exact ZOH of x' = A x + B f, x = [position, velocity].
        a = np.array([[0.0, 1.0, 0.0], [0.0, -DAMPING / MASS, 1.0 / MASS], [0.0, 0.0, 0.0]]) * H
        e = expm(a)
        self.F, self.G = e[:2, :2], e[:2, 2]
        self.x = np.zeros(2)
        self.k = 0         # samples so far (the clock: stamps k h)
        self.truth = []    # per sample, every die's world x
        self.roi_request = 0.0
        self.commands = {}
        self.cond = threading.Condition()
        self.tasks = []
        self.joint_pub = rospy.Publisher("joint_states", JointState, queue_size=100, tcp_nodelay=True)
        self.image_pub = rospy.Publisher("camera/image", Image, queue_size=100)
        self.info_pub = rospy.Publisher("camera/camera_info", CameraInfo, queue_size=100)
        self.command_sub = rospy.Subscriber("command", ForceCommand, self.on_command, queue_size=1000,
                                            tcp_nodelay=True)
        rospy.Subscriber("controller/task", ControllerTask, self.tasks.append, queue_size=100)
        self.action = actionlib.SimpleActionClient("controller/place_dies", PlaceDiesAction)

    def on_command(self, c):
        with self.cond:
            self.commands[c.header.stamp.to_nsec()] = c
            self.cond.notify_all()

    def die_position(self, i):
        """World x of die i (0-based): the table, its nominal place, its offset (the truth)."""
        return self.x[0] + self.nominal[i] + self.offsets[i]

    def frame(self, stamp):
        """The ROI where the controller asked for it, whole pixels; the dies in it."""
        n = int(round(self.roi_request / PIXEL))
        x_offset = min(max(n + SENSOR_PX // 2 - ROI_PX // 2, 0), SENSOR_PX - ROI_PX)
        s = 8  # supersampling: edges at 1/8 px
        canvas = np.full((ROI_PX * s, ROI_PX * s), 50, np.uint8)
        left = (x_offset - SENSOR_PX // 2) * PIXEL  # camera x of the ROI's first column
        for i in range(len(self.offsets)):
            u = (self.die_position(i) - left) / PIXEL
            u0, u1 = int(round((u - DIE / 2 / PIXEL) * s)), int(round((u + DIE / 2 / PIXEL) * s))
            v0, v1 = int(round((ROI_PX / 2 - DIE / 2 / PIXEL) * s)), int(round((ROI_PX / 2 + DIE / 2 / PIXEL) * s))
            if u1 > 0 and u0 < ROI_PX * s:
                self.cv2.rectangle(canvas, (u0, v0), (u1 - 1, v1 - 1), 200, thickness=-1)
        img = self.cv2.resize(canvas, (ROI_PX, ROI_PX), interpolation=self.cv2.INTER_AREA).astype(np.float64)
        img = self.cv2.GaussianBlur(img, (0, 0), 1.0) + self.rng.normal(0.0, READ_NOISE, img.shape)
        img = np.clip(np.round(img), 0, 255).astype(np.uint8)
        msg = self.Image(height=ROI_PX, width=ROI_PX, encoding="mono8", step=ROI_PX, data=img.tobytes())
        msg.header.stamp, msg.header.frame_id = stamp, "camera"
        info = self.CameraInfo(width=SENSOR_PX, height=SENSOR_PX, distortion_model="plumb_bob", D=[0.0] * 5)
        info.header = msg.header
        info.roi.x_offset, info.roi.y_offset = x_offset, SENSOR_PX // 2 - ROI_PX // 2
        info.roi.width, info.roi.height = ROI_PX, ROI_PX
        self.info_pub.publish(info)
        self.image_pub.publish(msg)

    def step(self):
        """One sample period: frame (every h_vision), encoder, the command for it, the plant."""
        stamp = rospy.Time(0, 0) + rospy.Duration(0, self.k * int(round(H * 1e9)))
        if self.k % FRAME_EVERY == 0:
            self.frame(stamp)
        self.truth.append([self.die_position(i) for i in range(len(self.offsets))])
        js = self.JointState(name=["table"], position=[self.x[0] + self.rng.normal(0.0, ENCODER_NOISE)])
        js.header.stamp, js.header.frame_id = stamp, "table"
        self.joint_pub.publish(js)
        with self.cond:
            if not self.cond.wait_for(lambda: stamp.to_nsec() in self.commands, timeout=5.0):
                raise RuntimeError("no command for the sample at %.6f s" % stamp.to_sec())
            c = self.commands.pop(stamp.to_nsec())
        f = c.force_n if math.isfinite(c.force_n) else 0.0
        self.roi_request = c.camera_roi_m if math.isfinite(c.camera_roi_m) else self.roi_request
        self.x = self.F @ self.x + self.G * f
        self.k += 1

    def run(self, dies=None, cancel_after_ticks=None, hold_ticks=0, timeout_s=120.0):
        """Sends a job (`dies`: 0-based dies of the layout, default all), then
        steps until the controller's result (cancelling the goal after
        `cancel_after_ticks` if given) and `hold_ticks` more.  Returns
        (result, state, per job die its true end error [m] or None, ticks).
        Calls continue the same machine: its plant, clock and camera."""
        from poi_motion.msg import PlaceDiesGoal
        dies = list(range(len(self.offsets))) if dies is None else list(dies)
        t0 = rospy.get_time()
        if self.k == 0:
            if not self.action.wait_for_server(rospy.Duration(timeout_s)):
                raise RuntimeError("no controller/place_dies server")
            while self.joint_pub.get_num_connections() == 0 or self.image_pub.get_num_connections() == 0:
                if rospy.get_time() - t0 > timeout_s:
                    raise RuntimeError("no controller or vision node subscribed")
                rospy.sleep(0.01)
        tasks_before = len(self.tasks)
        self.action.send_goal(PlaceDiesGoal(die_nominal_m=[self.nominal[i] for i in dies]))
        # The controller advertises its command once it has a job: wait for
        # that connection, or the first commands would go nowhere.
        while self.command_sub.get_num_connections() == 0:
            if rospy.get_time() - t0 > timeout_s:
                raise RuntimeError("the controller never published command (was the job refused?)")
            rospy.sleep(0.01)
        start, ended = self.k, None
        while not rospy.is_shutdown():
            self.step()
            if cancel_after_ticks is not None and self.k - start == cancel_after_ticks:
                self.action.cancel_goal()
            if ended is None and self.action.get_state() not in (0, 1):  # PENDING, ACTIVE: still placing
                ended = self.k
            if ended is not None and self.k - ended >= hold_ticks:
                break
            if rospy.get_time() - t0 > timeout_s:
                raise RuntimeError("the job did not end within %.0f s" % timeout_s)
        self.truth.append([self.die_position(i) for i in range(len(self.offsets))])
        # The true end error of each die the controller began: at the start of
        # the tick after its iteration (None if the run ended before that).
        errors = []
        for t in self.tasks[tasks_before:]:
            end = t.tick + int(round(t.iteration_s / H))
            die = dies[t.die - 1]
            errors.append(self.truth[end][die] - t.target_m if end < len(self.truth) else None)
        # The goal's status can arrive before its result (two topics): wait
        # for the result itself (the action client's DONE).
        self.action.wait_for_result(rospy.Duration(10.0))
        return self.action.get_result(), self.action.get_state(), errors, self.k - start


def main():
    rospy.init_node("example_machine")
    offsets = [v * 1e-6 for v in rospy.get_param("~offsets_um", [20.0, 15.0, 10.0, 5.0, 0.0])]
    m = Machine(offsets)
    result, state, errors, ticks = m.run()
    for i, e in enumerate(errors):
        print("die %d: true end error %+.3f um; the controller's estimate %+.3f +- %.3f um, %d frames" % (
            i + 1, e * 1e6, result.end_error_m[i] * 1e6, result.end_sigma_m[i] * 1e6, result.frames_fused[i]))
    return 0 if state == 3 and all(abs(e) < 1e-6 for e in errors) else 1


if __name__ == "__main__":
    sys.exit(main())
