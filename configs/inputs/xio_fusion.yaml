# x-io Technologies sensor logs (e.g. ../shared/data/xio_fusion/sensor_data.csv):
# gyroscope in deg/s, accelerometer in g, magnetometer in µT, time in seconds.
# The magnetometer is held at a lower rate than the rows: repeated values are dropped.
input:
  format: csv
  time: {column: "Time (s)", unit: s}
  streams:
    gyr:
      columns: ["Gyroscope X (deg/s)", "Gyroscope Y (deg/s)", "Gyroscope Z (deg/s)"]
      unit: deg/s
    acc:
      columns: ["Accelerometer X (g)", "Accelerometer Y (g)", "Accelerometer Z (g)"]
      unit: g
    mag:
      columns: ["Magnetometer X (uT)", "Magnetometer Y (uT)", "Magnetometer Z (uT)"]
      unit: uT
      drop_repeats: true
