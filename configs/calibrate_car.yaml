# `fuse calibrate` settings for a car log (wheel radii need the geometry; it is not guessed).
#   fuse calibrate sample_logs/car.csv --config configs/calibrate_car.yaml -o car_calib.yaml
calibrate:
  vehicle: {track: 1.62, nominal_radius: 0.31, left: rl, right: rr}
