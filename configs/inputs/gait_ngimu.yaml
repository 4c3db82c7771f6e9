# Foot-mounted NGIMU (../shared/data/gait_ngimu/short_walk.csv): gyro deg/s, acc g.
# Some rows repeat their time stamp; the reader keeps the first and counts the rest.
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
