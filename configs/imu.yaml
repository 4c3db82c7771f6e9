# IMU (6-D): attitude and gyro bias from gyroscope + accelerometer only (no magnetometer:
# the heading is then only dead-reckoned). Same filter as ahrs.yaml.
#   fuse run configs/imu.yaml sample_logs/phone.csv -o out/
model:
  name: attitude
sensors:
  gyr: {role: input}
  acc: {gate: 0.99}          # χ² gate at 1 % false alarms (the tuned default)
filter:
  type: ekf
  smoother: rts
