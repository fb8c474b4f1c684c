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
