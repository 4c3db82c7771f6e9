# The 22-state rigid body of lecture 5 (p, v, a in the world frame; q body-to-world; ω in the
# body; accelerometer and gyro biases) with the accelerometer and the gyroscope as
# measurements (not inputs): y_acc = R(q)ᵀ(a − g) + b_acc, y_gyro = ω + b_gyro.
# The quaternion is estimated multiplicatively (3-D attitude error in the covariance).
# Position is only dead-reckoned (no position sensor): expect it to drift. With the gyro as a
# measurement (not an input) the attitude is less accurate than ahrs.yaml's: on the aggressive
# simulated phone sample ~6° RMS inclination against ~1°, and without a magnetometer the
# heading is not observable (the noise PSDs below were chosen on that sample).
#   fuse run configs/rigid_body.yaml sample_logs/phone.csv -o out/
model:
  name: rigid_body
  params:
    # PSDs: jerk (m/s³)²·s, angular acceleration (rad/s²)²·s, bias random walks
    noise: [30, 30, 30, 30, 30, 30, 1.0e-6, 1.0e-6, 1.0e-6, 1.0e-8, 1.0e-8, 1.0e-8]
sensors:
  acc: {model: accelerometer, std: 0.2, gate: 0.9999}
  gyr: {model: gyroscope, std: 0.003}
filter:
  type: ekf
  smoother: rts
  init:
    std: {px: 0.01, py: 0.01, pz: 0.01, vx: 0.01, vy: 0.01, vz: 0.01, ax: 1, ay: 1, az: 1,
          dtheta_x: 0.1, dtheta_y: 0.1, dtheta_z: 3.0, omega_x: 1, omega_y: 1, omega_z: 1,
          bacc_x: 0.1, bacc_y: 0.1, bacc_z: 0.1, bgyro_x: 0.02, bgyro_y: 0.02, bgyro_z: 0.02}
