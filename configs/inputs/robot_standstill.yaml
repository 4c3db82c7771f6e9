# Industrial robot switched off (../shared/data/robot_standstill/): acc m/s², gyro rad/s at
# ~513 Hz. The magnetometer columns hold a normalised field (unit unknown, |m| ≈ 1.2); they are
# read as given and marked unit "1".
input:
  format: csv
  time: {column: t_s, unit: s}
  streams:
    acc: {columns: [acc_x, acc_y, acc_z], unit: m/s^2}
    gyr: {columns: [gyr_x, gyr_y, gyr_z], unit: rad/s}
    mag_raw: {columns: {x: mag_x, y: mag_y, z: mag_z}}
