# Audi A6 wheel speeds (../shared/data/audi_odometry/drive1.csv). Each wheel's speed is given
# in km/h computed with the nominal radius 0.31 m; dividing by that radius gives back the wheel's
# angular speed in rad/s. GPS repeats between ~1 Hz fixes: repeats are dropped.
# Vehicle: wheel base 2.84 m, front track 1.51 m, rear track 1.62 m.
input:
  format: csv
  time: {column: t_s, unit: s}
  streams:
    wheels:
      columns: {fl: w_FL_kmh, fr: w_FR_kmh, rl: w_RL_kmh, rr: w_RR_kmh}
      unit: km/h
      radius: 0.31
    gnss:
      columns: {lat: gps_lat_deg, lon: gps_lon_deg}
      unit: deg
      drop_repeats: true
