# Target tracking with the coordinated-turn model, polar velocity (px py v h omega), on noisy
# position measurements; UKF (the CT model is nonlinear) with the RTS smoother.
#   fuse simulate target -o target.csv && fuse run configs/tracking_ct.yaml target.csv -o out/
model:
  name: ct_polar
  params: {noise: [1.0, 0.05]}               # PSDs of acceleration and yaw acceleration
sensors:
  gnss: {model: gnss_position, std: 2.0, gate: 0.9999, params: {dim: 2}}
filter:
  type: ukf
  smoother: rts
  init:
    x0: {v: 10}
    std: {v: 10, h: 3.2, omega: 0.3}
