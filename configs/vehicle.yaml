# Vehicle: coordinated turn (polar velocity) with the gyro z bias and the rear wheels' radius
# scale factors as states (vehicle_ct: px py v h omega bgz kl kr), so the radii are estimated
# online. Measurements: the rear wheels' angular speeds (rl, rr — the raw wheel speeds rather
# than the virtual vₓ/ψ̇, whose errors are correlated through the radii), the gyro yaw rate,
# and GNSS positions when present (lat/lon → local ENU about the first fix). Through a GNSS
# outage the wheels and the gyro keep dead-reckoning with the radii learned before it.
#   fuse run configs/vehicle.yaml sample_logs/car.csv -o out/
model:
  name: vehicle_ct
sensors:
  wheels:
    model: rear_wheel_speeds
    params: {track: 1.62, nominal_radius: 0.31, components: [rl, rr]}
    gate: 0.9999
  gyr:
    model: yaw_rate_gyro
    std: 0.002
    params: {components: [z]}
  gnss:
    model: gnss_position
    std: 3.0          # consumer GPS
    gate: false        # consumer GPS ungated: on the Audi drive a 0.9999 gate (with the 5 s
                       # gate_timeout) rejected fixes the radius estimate needed (outage error
                       # 25.8 m vs 11.7 m, benchmarks/bench_vehicle_audi.py)
    params: {dim: 2}
filter:
  # the initial heading is the direction of the first GNSS displacement of ≥ 20 m (σ 0.3 rad);
  # an EKF linearised at a heading that is far off can diverge on the first fixes
  type: ekf
  smoother: rts
  init:
    x0: {v: 0, omega: 0, kl: 1, kr: 1}
    std: {px: 3, py: 3, v: 1, omega: 0.1, bgz: 0.01, kl: 0.01, kr: 0.01}
