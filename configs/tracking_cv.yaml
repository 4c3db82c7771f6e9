# Target tracking with a constant-velocity model (2 integrators in 2-D: px py vx vy) on noisy
# position measurements (a gnss stream with local x y in metres, or lat/lon).
#   fuse simulate target -o target.csv && fuse run configs/tracking_cv.yaml target.csv -o out/
model:
  name: kinematic
  params: {dim: 2, order: 2, noise: 1.0}      # white acceleration noise PSD [(m/s²)²·s]
sensors:
  gnss: {model: gnss_position, std: 2.0, gate: 0.9999, params: {dim: 2}}
filter:
  type: ekf
  smoother: rts
  init:
    std: {vx: 20, vy: 20}
