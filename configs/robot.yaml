# Ground robot (what ROS robot_localization users run): coordinated turn with the gyro z bias
# and the wheel odometry's speed and turn-rate scales as states (robot_ct: px py v h omega bgz
# kv kw). Measurements: the odometry twist (linear x, angular z: odometry_twist, vx = kv·v,
# wz = kw·ω), the gyro's yaw rate (yaw_rate_gyro, ω + bgz) and the GNSS fixes, each with the
# covariance its NavSatFix carries (per-fix R; `std` for fixes without one). A skid-steer
# robot's odometry yaw rate is off by a factor (kw, learnt against the gyro); the gyro carries
# the heading. The mapping rotates the Husky's IMU (mounted with +y up) into x forward, z up;
# without it the run stops: "gyr z is horizontal in this log".
#   fuse run configs/robot.yaml ../shared/data/husky_mcap -i configs/inputs/husky.yaml -o out/
model:
  name: robot_ct
sensors:
  odom:
    model: odometry_twist
    components: [vx, wz]
    # the odometry's errors are wheel slip (skid steering), not white: its sample-to-sample
    # noise (0.015 m/s, 0.007 rad/s) as std makes the filter trust it too much (GNSS NIS
    # mean 3.3 instead of 2.9, closure vs GNSS 5.1 m instead of 4.5 m)
    std: [0.05, 0.1]
  gyr:
    model: yaw_rate_gyro
    components: [z]
    std: 0.01           # white noise of gyr z on this log (first differences / √2: 0.011)
  gnss:
    model: gnss_position
    std: 3.0            # for fixes without a covariance (the Husky's all carry one)
    gate: 0.9999
    params: {dim: 2}
filter:
  type: ekf
  smoother: rts
  init:
    x0: {v: 0, omega: 0, kv: 1, kw: 1}
    std: {px: 3, py: 3, v: 0.2, omega: 0.1, bgz: 0.01, kv: 0.05, kw: 0.3}
