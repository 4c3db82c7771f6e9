# Xsens IMU in a car with GPS positions in a local frame (../shared/data/car_imu_gps/):
# pass the folder (or both files). IMU in m/s² and rad/s at 100 Hz, GPS in metres at 1 Hz.
input:
  format: csv
  time: {column: t_s, unit: s}
  files:
    - match: "*_imu_*.csv"
      streams:
        acc: {columns: [ax_mps2, ay_mps2, az_mps2], unit: m/s^2}
        gyr: {columns: [wx_radps, wy_radps, wz_radps], unit: rad/s}
    - match: "*_gps_*.csv"
      streams:
        gnss: {columns: {x: X_m, y: Y_m, z: Z_m}, unit: m}
