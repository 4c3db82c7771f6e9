# Vehicle: coordinated turn (polar velocity) with the gyro z bias and all four wheels' radius
# scale factors as states (vehicle_4w: px py v h omega bgz kfl kfr krl krr), so the radii are
# learnt while GNSS is available and carried through an outage. Measurements:
#   wheels  all four wheels' angular speeds (four_wheel_speeds). The front wheels steer, but a
#           wheel rolls along its own ground velocity whatever the steering angle, so each
#           front wheel still measures |v_body + ω × r| (rigid-body geometry, no steering
#           angle needed): four wheels give the yaw rate twice, with independent radius errors.
#   gyr     the gyro's yaw rate when the log has one (the Audi drive has none).
#   gnss    positions (lat/lon → local ENU about the first fix).
#   fuse run configs/vehicle.yaml sample_logs/car.csv -o out/
#   fuse run configs/vehicle.yaml drive.csv -i configs/inputs/audi_odometry.yaml -o out/
# Measured on ../shared/data/audi_odometry/drive1.csv with GNSS withheld for the last 40 %
# (benchmarks/bench_vehicle_audi.py): see the comments at each choice below.
model:
  name: vehicle_4w
sensors:
  wheels:
    model: four_wheel_speeds
    std: 0.05
    params: {track_front: 1.51, track_rear: 1.62, wheelbase: 2.84, nominal_radius: 0.31}
    # ungated: at the first metres after a standstill (one wheel still reading 0 between
    # teeth) a 0.9999 gate rejected the wheels until its timeout and the filter coasted
    gate: false
  gyr:
    model: yaw_rate_gyro
    std: 0.002
    components: [z]
  gnss:
    model: gnss_position
    # consumer GPS: 5 m is the cross-track residual std of this GPS about the smoothed
    # wheel track (4.5 m; its errors are correlated over ~3 fixes and it lags behind the car
    # by up to 30 m while it accelerates from a standstill)
    std: 5.0
    params:
      dim: 2
      # the Audi logger records a fix ~0.75 s after the instant it describes: scanning the
      # lag of the GNSS fixes against the smoothed wheel track gave the smallest residual
      # at 0.5–1.0 s (along-track mean −4.5 m at 0 s, +1.6 m at 0.75 s); set 0 for a
      # receiver that stamps its fixes (the simulated car sample)
      latency: 0.75
    # gated; after 15 s of rejections the fixes are taken again with the position's
    # covariance matched to them (the wheels' learnt scales keep dead reckoning within ~1 %
    # over 15 s, longer than this GPS's lag after a start; with a 5 s timeout the lagging
    # fixes were forced in while the car accelerated and the heading was lost)
    gate: 0.9999
    gate_timeout: 15
filter:
  # the initial heading is the direction of the first GNSS displacement of ≥ 20 m (σ 0.3 rad)
  type: ekf
  smoother: rts
  init:
    x0: {v: 0, omega: 0, kfl: 1, kfr: 1, krl: 1, krr: 1}
    std: {px: 3, py: 3, v: 1, omega: 0.1, bgz: 0.01, kfl: 0.01, kfr: 0.01, krl: 0.01,
          krr: 0.01}
