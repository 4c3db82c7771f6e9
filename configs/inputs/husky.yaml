# Clearpath Husky, ROS 2 MCAP (../shared/data/husky_mcap/): IMU at 30 Hz, wheel odometry at
# 10 Hz, NavSatFix at 2.5 Hz.
# The IMU is mounted rotated: its +y axis points up (the accelerometer reads +9.8 on y at rest,
# and gyro y follows the odometry's yaw rate with slope 0.99), its −z axis forward (acc z
# follows −dv/dt) and its −x axis to the left (acc x follows −v·ω). `axes` rotates the
# vectors into the robot's frame (x forward, y left, z up): new x = −z, new y = −x, new z = y
# (a proper rotation, det +1). The IMU's own orientation quaternion is not read: it is in the
# device's frame (axes: permutes vector components, it cannot rotate a quaternion), and a
# planar run compared with it would report a 90° "difference" that is only the mounting
# (benchmarks/bench_robot_husky.py reads it without this mapping and rotates it).
# The fixes carry their covariance (type 1, "approximated", diagonal ENU): read as var_e,
# var_n, var_u, used per fix as R (fusecli/engines/ground.py).
input:
  format: mcap
  streams:
    acc: {topic: /imu/data, axes: [-z, -x, y]}
    gyr: {topic: /imu/data, axes: [-z, -x, y]}
    odom: {topic: /husky_velocity_controller/odom}
    gnss:
      topic: /fix
      fields:
        lat: latitude
        lon: longitude
        alt: altitude
        var_e: "position_covariance[0]"
        var_n: "position_covariance[4]"
        var_u: "position_covariance[8]"
        cov_type: position_covariance_type
