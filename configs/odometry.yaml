# Wheel-speed dead reckoning of (X, Y, ψ): the rear wheels' angular speeds become the odometry
# inputs vₓ = (ω_l r_l + ω_r r_r)/2 and ψ̇ = (ω_r r_r − ω_l r_l)/B (lecture 5, virtual sensors).
# Calibrated radii: `fuse calibrate` on a drive with GNSS writes them (pass --calibration), or
# set radius_left/radius_right here. Without measurements the covariance grows with distance.
#   fuse run configs/odometry.yaml sample_logs/car.csv -o out/
model:
  name: odometry
  params: {noise: [0.05, 0.01]}             # PSDs of the vₓ and ψ̇ input errors
sensors:
  wheels:
    role: input
    model: wheel_odometry
    params: {track: 1.62, radius: 0.31, left: rl, right: rr}
filter:
  type: ekf
  init:
    std: {px: 0.01, py: 0.01, psi: 0.01}
