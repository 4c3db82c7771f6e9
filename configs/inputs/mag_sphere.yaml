# MPU6050 + HMC5883L logs, one CSV per sensor (../shared/data/mag_sphere/full_sphere/ or
# static_10min/): pass the folder as the log. Units inferred from magnitudes: mag gauss,
# acc g, gyro deg/s.
input:
  format: csv
  time: {column: t_s, unit: s}
  files:
    - match: "*compass*.csv"
      streams:
        mag: {columns: [mx_gauss, my_gauss, mz_gauss], unit: gauss}
    - match: "*accelerometer*.csv"
      streams:
        acc: {columns: [ax_g, ay_g, az_g], unit: g}
    - match: "*gyroscope*.csv"
      streams:
        gyr: {columns: [gx_dps, gy_dps, gz_dps], unit: deg/s}
