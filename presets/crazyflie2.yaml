# Crazyflie 2.1 in x configuration: the course's vehicle (script sec. 2.6.1).
#
# Sources of the numbers:
#  [B] Bitcraze, Crazyflie 2.1 datasheet: 27 g take-off weight, 92 mm motor-to-motor
#      diagonal, 7x16 mm coreless motors with 45 mm propellers, max. recommended
#      payload 15 g.
#  [F] J. Foerster, "System Identification of the Crazyflie 2.0 Nano Quadrocopter",
#      BSc thesis, ETH Zurich, 2015: inertia tensor and torque-to-thrust ratio.
name: Crazyflie 2.1 (x)
version: 1
description: >
  The 27 g Crazyflie with motion-capture markers, flying in x configuration.
  Rotor 1 is front-right (M1), numbered clockwise seen from above.
vehicle:
  # 27 g bare [B] plus about 5 g of markers and their mount, as flown in the lab.
  mass: 0.032
  gravity: 9.81
  # Principal moments of [F] (16.57, 16.66, 29.26 x 1e-6 kg m^2), rounded.
  inertia: [1.66e-5, 1.66e-5, 2.93e-5]
  cog_offset: [0.0, 0.0]
  # Body drag is negligible at lab speeds (script sec. 2.2).
  body_drag: [0.0, 0.0, 0.0]
  # The coreless motors spin up in a few tens of ms; 0 keeps the script's model
  # (thrust follows the command at once, discussion 2.6.2 c).
  motor_time_constant: 0.0
  # Arms: 92 mm diagonal [B] -> 46 mm from the centre -> 32.5 mm along x and y.
  # c: torque-to-thrust ratio 0.005964552 m [F], rounded; sign = spin direction.
  # thrust_max: about 60 g of total thrust (27 g + 15 g payload at ~70 % throttle [B])
  # -> 0.15 N per motor.
  rotors:
    - {x:  0.0325, y: -0.0325, c: -0.006, thrust_min: 0.0, thrust_max: 0.15, efficiency: 1.0}
    - {x: -0.0325, y: -0.0325, c:  0.006, thrust_min: 0.0, thrust_max: 0.15, efficiency: 1.0}
    - {x: -0.0325, y:  0.0325, c: -0.006, thrust_min: 0.0, thrust_max: 0.15, efficiency: 1.0}
    - {x:  0.0325, y:  0.0325, c:  0.006, thrust_min: 0.0, thrust_max: 0.15, efficiency: 1.0}

# Control (script sec. 4.3): cascaded, decoupled. PID gains are in acceleration units
# (position: m/s^2 per m; attitude: rad/s per rad; rate: rad/s^2 per rad/s), so they read
# the same on any vehicle. Tuned for 1 m steps in x, y, z and a 90 deg yaw step, and for the
# +-0.5 m / 45 deg steps of the repeating test below, with < 10 % overshoot and < 3 s 2 %
# settling (checked in tests/test_closed_loop.py and tests/test_prediction.py).
controller:
  type: pid                  # pid | lqr
  inner_rate_hz: 500         # gyro rate of the course's Crazyflie firmware (sec. 4.3.2)
  outer_rate_hz: 100         # motion capture, sec. 4.3.2 mentions up to 200 Hz
  model: {}                  # the controller's belief = the true vehicle; e.g. {mass: 0.030}
  pid:
    position:
      # ki 0.1: enough to remove a CoG offset's drift; 0.5 wound up while the tilt limit held
      # a 0.5 m step and crept back for > 4 s (2 % settling missed in the repeating test)
      x: {kp: 10.0, ki: 0.1, kd: 5.0}
      y: {kp: 10.0, ki: 0.1, kd: 5.0}
      z: {kp: 64.0, ki: 24.0, kd: 12.0}
    attitude:
      roll: {kp: 10.0, ki: 10.0}
      pitch: {kp: 10.0, ki: 10.0}
      yaw: {kp: 6.0, ki: 4.0}
    rate:
      roll: {kp: 80.0}
      pitch: {kp: 80.0}
      yaw: {kp: 60.0}
  lqr:
    # Q diagonal per channel state (x: [p_x, v_x, pitch], z: [p_z, v_z], yaw: [yaw],
    # rate: [omega]) plus one entry for the error integral when integral is true; R scalar.
    x: {Q: [1.0, 0.3, 0.1], R: 1.0}
    y: {Q: [1.0, 0.3, 0.1], R: 1.0}
    z: {Q: [1.0, 0.03, 3.0], R: 0.03, integral: true}
    yaw: {Q: [1.0, 1.0], R: 0.03, integral: true}
    rate:
      # R = 1 / (120 J_ii)^2: a proportional pole near 120 rad/s (eq. 4.11)
      roll: {Q: [1.0, 1.0e4], R: 2.5e5, integral: true}
      pitch: {Q: [1.0, 1.0e4], R: 2.5e5, integral: true}
      yaw: {Q: [1.0, 1.0e4], R: 8.1e4, integral: true}
  limits: {max_tilt: 0.5, max_rate: 6.0, max_yaw_rate: 3.0}   # rad, rad/s

# Reference generator (sec. 3.1.2): the repeating standard test, "excite all in turn"
# (the Reference tab rebuilds it): x, y, z, then yaw each step +0.5 m (+45 deg) for 4 s and
# -0.5 m (-45 deg) for 4 s about hover at (0, 0, 1), yaw 0, while the others hold; the cycle
# repeats every 32 s, so a changed gain shows in the next step of its channel.
reference:
  x:   {type: steps, values: [0.5, -0.5, 0, 0, 0, 0, 0, 0], hold: 4.0, initial: 0.0}
  y:   {type: steps, values: [0, 0, 0.5, -0.5, 0, 0, 0, 0], hold: 4.0, initial: 0.0}
  z:   {type: steps, values: [1, 1, 1, 1, 1.5, 0.5, 1, 1], hold: 4.0, initial: 1.0}
  yaw: {type: steps, values: [0, 0, 0, 0, 0, 0, 0.7853981633974483, -0.7853981633974483], hold: 4.0,
        initial: 0.0}

# What each step response must meet (the dashboard draws it; 'Suggest gains' aims for it).
requirements:
  x:   {overshoot: 10, settling: 3.0}
  y:   {overshoot: 10, settling: 3.0}
  z:   {overshoot: 10, settling: 3.0}
  yaw: {overshoot: 10, settling: 3.0}

simulation:
  dt: 0.001                  # s, RK4 plant step
  duration: 10.0             # s
  initial_state: {position: [0.0, 0.0, 1.0], yaw: 0.0}
  start: hover               # hover | ground

# Sensors and estimators (issue 7, script sec. 4.3.2; format in presets/README.md). Both
# estimators are ideal here, so the controllers see the true state and the sensors are
# unused: set them to complementary / kalman, or load crazyflie2_estimation.yaml.
# Sources of the numbers:
#  [BMI] Bosch Sensortec, BMI088 datasheet (the Crazyflie 2.1's IMU): gyroscope noise
#        density 0.014 deg/s/sqrt(Hz), zero-rate offset +-1 deg/s; accelerometer noise
#        density 175 ug/sqrt(Hz), zero-g offset +-20 mg.
#  [CF]  Bitcraze firmware: the IMU is read at 1 kHz and the gyro offset is calibrated
#        while the vehicle sits still at start-up.
#  [MC]  Vicon / OptiTrack marketing figures and lab experience: sub-millimetre position
#        noise, 100-200 Hz, a few ms of latency plus the radio link to the vehicle.
# A per-sample std is the noise density times sqrt(rate) (the task's convention; with the
# sensor's bandwidth at rate/2 it would be 1/sqrt(2) of this).
estimation:
  seed: 0
  sensors:
    gyro:
      rate_hz: 1000            # [CF]
      noise: 0.0077            # rad/s: 0.014 deg/s/sqrt(Hz) [BMI] * sqrt(1000 Hz) = 0.44 deg/s
      bias: [0.002, -0.0015, 0.001]   # rad/s: ~0.1 deg/s left after the start-up calibration
                               # [CF] of the +-1 deg/s offset [BMI] (assumed)
      bias_walk: 1.0e-4        # rad/s/sqrt(s): typical consumer MEMS bias instability (assumed;
                               # the BMI088 datasheet gives none)
    accelerometer:
      rate_hz: 1000            # [CF]
      noise: 0.054             # m/s^2: 175 ug/sqrt(Hz) [BMI] * 9.81 * sqrt(1000 Hz)
      bias: [0.02, -0.02, 0.03]   # m/s^2: ~2-3 mg after calibration of the +-20 mg offset (assumed)
    mocap:
      rate_hz: 100             # [MC]; the outer loop runs at this rate too
      position_noise: 0.0003   # m, sub-millimetre [MC]
      attitude_noise: 0.005    # rad per Euler angle: 0.3 mm over the ~4 cm marker base
      latency: 1               # samples = 10 ms: camera processing plus the radio link [MC]
      dropout: 0.01            # a sample in a hundred lost (occluded markers, radio), assumed
  attitude: {estimator: ideal, source: mocap, crossover_hz: 1.0}
  # source mocap: without body drag the accelerometer senses only the thrust along body z,
  # so its "gravity direction" says level whatever the tilt; try source: accelerometer to see it.
  position: {estimator: ideal, process_noise: 0.054, measurement_noise: 0.0003, use_accelerometer: true}
  # process_noise = the accelerometer's noise, measurement_noise = the mocap's: the filter's
  # model matches the sensors (biases aside).
